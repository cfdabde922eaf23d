// The web client's matrix root (web/src/matrix-root.ts) as a filter for the
// scipy oracle: reads [{ m: Affine2, n }] as JSON on stdin, writes the roots
// (null where there is no real root) as JSON on stdout.
import { readFileSync } from "node:fs";
import { rootAffine, type Affine2 } from "../../../web/src/matrix-root";

const cases = JSON.parse(readFileSync(0, "utf8")) as Array<{ m: Affine2; n: number }>;
process.stdout.write(JSON.stringify(cases.map((c) => rootAffine(c.m, c.n) ?? null)));
