#!/usr/bin/env python3
"""Oracle test: the web client's matrix root against scipy's fractional_matrix_power.

The fast exponentiation blur (web/src/blur.ts) needs T = M^(1/n) of a 2D
affine screen map M. This draws random affine maps (rotations up to 175
degrees either way, scalings 0.5..2, shears, translations of hundreds of
pixels; and a few hand-picked ones: pure translation, 179 degrees, a strong
shear), sorts them by numpy's eigenvalues of the linear part (a real
principal root exists unless one lies on the closed negative real axis, as
near-half turns with unequal scales do), asks web/src/matrix-root.ts (run under node with tsx) for the n-th
root, n = 2..256, and compares it with the real part of
scipy.linalg.fractional_matrix_power(M, 1/n) on the 3x3 homogeneous matrix:
the largest coefficient difference, relative to the largest coefficient of
the root, must stay under 1e-9, and the imaginary part scipy drops under 1e-9 too.

Where there is no real principal root the client must return none (and
draws the frame unblurred). For a half turn, a reflection and a negative
scale this also checks that scipy's root is complex indeed (imaginary part
over 0.1) and that its real part, raised back to the n-th power, misses M:
taking the real part is no way out.

    .venv/bin/python cluster/tests/oracles/matrix_root_scipy.py
"""
import argparse
import json
import os
import subprocess
import sys

import numpy as np
import scipy
from scipy.linalg import fractional_matrix_power

TOLERANCE = 1e-9
ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))


def affine(m: np.ndarray) -> dict:
    return {"a": m[0, 0], "b": m[0, 1], "e": m[0, 2], "c": m[1, 0], "d": m[1, 1], "f": m[1, 2]}


def matrix(a: dict) -> np.ndarray:
    return np.array([[a["a"], a["b"], a["e"]], [a["c"], a["d"], a["f"]], [0.0, 0.0, 1.0]])


def has_real_root(m: np.ndarray) -> bool:
    """No eigenvalue of the linear part on the closed negative real axis."""
    ev = np.linalg.eigvals(m[:2, :2])
    return not any(abs(v.imag) < 1e-12 and v.real <= 0 for v in ev)


def rotation(deg: float, e: float = 0.0, f: float = 0.0) -> np.ndarray:
    t = np.radians(deg)
    return np.array([[np.cos(t), -np.sin(t), e], [np.sin(t), np.cos(t), f], [0.0, 0.0, 1.0]])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=300)
    ap.add_argument("--seed", type=int, default=20040613)
    args = ap.parse_args()

    rng = np.random.default_rng(args.seed)
    drawn = []
    for _ in range(args.samples):
        s = np.diag([*rng.uniform(0.5, 2.0, 2), 1.0])
        shear = np.eye(3)
        shear[0, 1] = rng.uniform(-0.5, 0.5)
        m = rotation(rng.uniform(-175, 175), *rng.uniform(-400, 400, 2)) @ shear @ s
        drawn.append(m)
    with_root = [m for m in drawn if has_real_root(m)] + [
        np.array([[1.0, 0.0, 37.5], [0.0, 1.0, -12.0], [0.0, 0.0, 1.0]]),
        rotation(179.0, 320.0, 240.0),
        np.array([[1.0, 3.0, 0.0], [0.0, 1.0, 5.0], [0.0, 0.0, 1.0]]),
    ]
    drawn_no_root = [m for m in drawn if not has_real_root(m)]
    no_root = [
        rotation(180.0, 640.0, 480.0),
        np.diag([1.0, -1.0, 1.0]),
        np.array([[-1.0, 0.0, 640.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
        np.diag([-2.0, -0.5, 1.0]),
    ]
    ns = [2, 4, 8, 16, 32, 64, 128, 256]
    cases = (
        [(m, int(rng.choice(ns))) for m in with_root]
        + [(m, int(rng.choice(ns))) for m in drawn_no_root]
        + [(m, n) for m in no_root for n in (2, 16)]
    )

    run = subprocess.run(
        [os.path.join(ROOT, "node_modules", ".bin", "tsx"), os.path.join(ROOT, "cluster", "tests", "oracles", "matrix_root.ts")],
        input=json.dumps([{"m": affine(m), "n": n} for m, n in cases]),
        capture_output=True,
        text=True,
        check=False,
        cwd=ROOT,
    )
    if run.returncode != 0:
        print(run.stderr, file=sys.stderr)
        print(f"FAIL: matrix_root.ts exited {run.returncode}")
        return 1
    ours = json.loads(run.stdout)
    if len(ours) != len(cases):
        print(f"FAIL: {len(ours)} answers for {len(cases)} questions")
        return 1

    ok = True
    worst, worst_imag, worst_case = 0.0, 0.0, None
    for (m, n), r in zip(cases[: len(with_root)], ours):
        ref = fractional_matrix_power(m, 1.0 / n)
        worst_imag = max(worst_imag, float(np.abs(np.imag(ref)).max()))
        if r is None:
            print(f"FAIL: no root for a map that has one (n = {n}):\n{m}")
            ok = False
            continue
        err = float(np.abs(matrix(r) - np.real(ref)).max() / np.abs(np.real(ref)).max())
        if err > worst:
            worst, worst_case = err, (m, n)
    print(f"web matrix-root vs scipy {scipy.__version__} fractional_matrix_power, {len(with_root)} affine maps, n = 2..256:")
    print(f"  largest relative coefficient difference {worst:.2e} (tolerance {TOLERANCE:g})")
    print(f"  largest imaginary part scipy dropped {worst_imag:.2e}")
    if worst > TOLERANCE or worst_imag > TOLERANCE:
        print(f"FAIL: worst at n = {worst_case[1]}:\n{worst_case[0]}")
        ok = False

    k = len(with_root)
    refused = sum(r is None for r in ours[k : k + len(drawn_no_root)])
    print(f"  {len(drawn_no_root)} drawn maps with a negative real eigenvalue: {refused} without a root from ours")
    ok &= refused == len(drawn_no_root)
    for (m, n), r in zip(cases[k + len(drawn_no_root) :], ours[k + len(drawn_no_root) :]):
        ref = fractional_matrix_power(m, 1.0 / n)
        imag = float(np.abs(np.imag(ref)).max())
        back = float(np.abs(np.linalg.matrix_power(np.real(ref), n) - m).max())
        print(f"  no real root (n = {n}, diag {np.diag(m)[:2]}): ours {r}, scipy's imaginary part {imag:.2f}, real part^n misses by {back:.2f}")
        if r is not None or imag < 0.1 or back < 0.1:
            print("FAIL: expected no real root from ours, and a complex one from scipy")
            ok = False

    passed = 1 if ok else 0
    print(f"{passed} passed, {1 - passed} failed")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
