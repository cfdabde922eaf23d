// ESLint for the web client: ESLint's recommended rules and typescript-eslint's
// (without type information). The generated protobuf bindings and the build
// are left out.
import js from "@eslint/js";
import { defineConfig, globalIgnores } from "eslint/config";
import tseslint from "typescript-eslint";

// A parameter named _x may go unused, as tsc's noUnusedParameters allows (a
// stand-in whose signature matches what it stands in for).
const unusedParameters = { rules: { "@typescript-eslint/no-unused-vars": ["error", { argsIgnorePattern: "^_" }] } };

export default defineConfig(
  globalIgnores(["dist/", "src/gen/", ".stryker-tmp/"]),
  js.configs.recommended,
  tseslint.configs.recommended,
  unusedParameters,
);
