// ESLint for the end-to-end tests: ESLint's recommended rules and
// typescript-eslint's (without type information). Playwright's output is
// left out.
import js from "@eslint/js";
import { defineConfig, globalIgnores } from "eslint/config";
import tseslint from "typescript-eslint";

export default defineConfig(globalIgnores(["test-results/", "playwright-report/"]), js.configs.recommended, tseslint.configs.recommended);
