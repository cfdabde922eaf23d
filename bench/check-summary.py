"""Checks a `trompe bench` output folder: what its summary must show, not
only that it has its keys.

    python3 bench/check-summary.py DIR [--profile smoke|quick|full]

The figures bounded here are the smoke profile's (256x192, the first
second of each path, P = 2), as `trompe bench --smoke` gives them today;
each bound names the figure it was set from and why its margin is what it
is. On another profile only the checks that hold for any profile run.
"""
import argparse
import json
import math
import pathlib
import sys

# Smoke profile, measured on a 2-core machine (two runs, with other work
# sharing the cores): mean per-frame RMS of the walk at 1 px 3.8012 both
# times (full re-render: 3.157), render-time ratio 0.81 and 0.67, bytes
# ratio 0.72 and 0.65. The walk is one second long, so reuse has no time
# to pay: the ratios are near 1 and bound a regression, not the 20x goal.
SMOKE_RMS = 3.80
# The cost model is calibrated by timing renders on a busy machine and
# steers the simulated schedule; the two runs above differed 3.5x in its
# fixed cost and 1.7x in its per-texel cost and gave the same RMS to four
# digits. Ten per cent over today's is a regression (a missing 20x20 px
# object at 256x192 alone adds more); twenty per cent under it means the
# reference or the comparison changed, and the figure here must be renewed.
SMOKE_RMS_RANGE = (0.8, 1.1)
# Screen shipping over impostors at equal error, which the calibration
# moves: render time 0.81, 0.67 and 0.47, bytes 0.72, 0.65 and 0.38 over
# three runs, the last with three builds sharing the 2 cores (the cost
# model measured 10.5 s per Mtexel, five times the idle figure, and the
# simulated schedule follows it; the RMS stayed 3.8012). Under 0.2 the
# impostors cost twice what they did on the busiest run; over 50 a
# one-second walk cannot have reused that much, so something was not
# rendered at all.
SMOKE_RATIO_RANGE = (0.2, 50.0)
# Bytes count what reached the client within the path (superseded and
# empty renders are never sent), while render time counts every render
# started: the smoke walk's ground patch takes longer than the one-second
# path, so it costs render time and sends nothing. Measured 68.8 on the
# smoke walk (48.4 on the quick one) with the session-driven replay; over
# 500 the impostors sent under 1/500 of a frame stream's bytes, which a
# walk that shows its impostors cannot do.
SMOKE_BYTES_RATIO_RANGE = (0.2, 500.0)
# The GPU model's fit (eq. 1) of the wgpu compositor: relative RMS of the
# fit to the measured draw times, 0.24 (additive) and 0.30 (max) today on
# lavapipe, whose timings a busy CPU makes noisy; past 0.75 the model
# explains little of what it fits.
GPU_FIT_RMS_RELATIVE = 0.75
# The codec comparison's rows (bench/src/codecs.rs), and the gateway's
# default error budget (gateway/src/codec.rs DEFAULT_MAX_RMS) its own pick
# must stay within on every impostor.
CODECS = ["raw", "rle", "zlib", "webp-lossless", "webp-near-lossless-60", "webp-lossy-q90", "gateway-auto-rms-0.5"]
LOSSLESS_CODECS = ["raw", "rle", "zlib", "webp-lossless"]
GATEWAY_MAX_RMS = 0.5


def fail(msg):
    print(f"check-summary: {msg}", file=sys.stderr)
    sys.exit(1)


def check(ok, msg):
    if not ok:
        fail(msg)


def finite(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=pathlib.Path)
    ap.add_argument("--profile", default=None, help="the profile's name (default: read from summary.json)")
    args = ap.parse_args()
    out = args.out
    s = json.loads((out / "summary.json").read_text())
    keys = [
        "render_time_ratio_vs_screen_shipping",
        "bytes_ratio_vs_screen_shipping",
        "mean_rms_walk_1px",
        "full_rerender_walk_rms",
        "equal_error_on_screen_shipping_curve",
        "walk_1px",
        "screen_shipping_at_equal_error",
        "tables_1_2_match",
        "gpu_model",
        "error_budget",
        "profile",
        "mean_rms_lookaround_1px",
        "missing_area_lookaround",
        "startup_s",
        "startup_bytes",
        "startup",
        "viewpoint_to_screen_ms_median",
        "viewpoint_to_screen_sim_ms_median",
        "fps_ratio_200ms_latency",
        "targets",
        "mean_rms_lookaround_1px_no_turn_prediction",
        "missing_area_lookaround_no_turn_prediction",
        "impostor_mpix_per_core_s",
        "embree_bound_fraction",
        "embree_bound",
        "codec_table",
        "bytes_ratio_vs_h264",
        "render_time_ratio_vs_h264",
        "h264_bytes",
        "video_shipping",
    ]
    missing = [k for k in keys if k not in s]
    check(not missing, f"{out}/summary.json lacks {missing}")
    profile = args.profile or s.get("profile", {}).get("name")

    # Renders are charged their Embree queries at a measured time per query
    # for their kind (a run given --cost with two numbers charges texels).
    rays = s.get("cost_model", {}).get("ns_per_ray")
    if rays is not None:
        kinds = ["impostor_ns", "ground_ns", "frame_ns"]
        check(all(finite(rays.get(k)) and rays[k] > 0 for k in kinds), f"cost_model.ns_per_ray: {rays}")

    # Eq. 3 and 4 against the paper's tables, digit for digit.
    check(s["tables_1_2_match"] is True, f"eq. 3 and 4 against Tables 1 and 2: {s.get('tables_1_2_mismatches')}")

    # The headline ratios are what the summary's own figures say they are.
    walk, ship = s["walk_1px"], s["screen_shipping_at_equal_error"]
    for name, x in [("walk_1px.render_s", walk["render_s"]), ("walk_1px.bytes", walk["bytes"]), ("screen_shipping_at_equal_error.render_s", ship["render_s"]), ("screen_shipping_at_equal_error.bytes", ship["bytes"])]:
        check(finite(x) and x > 0, f"{name} is {x}")
    time_ratio, bytes_ratio = s["render_time_ratio_vs_screen_shipping"], s["bytes_ratio_vs_screen_shipping"]
    check(math.isclose(time_ratio, ship["render_s"] / walk["render_s"], rel_tol=1e-9), f"render-time ratio {time_ratio} is not {ship['render_s']} / {walk['render_s']}")
    check(math.isclose(bytes_ratio, ship["bytes"] / walk["bytes"], rel_tol=1e-9), f"bytes ratio {bytes_ratio} is not {ship['bytes']} / {walk['bytes']}")

    # The equal-error point is interpolated on screen shipping's curve, not
    # taken from its nearest end.
    check(s["equal_error_on_screen_shipping_curve"] is True, f"the walk's RMS {s['mean_rms_walk_1px']} lies off screen shipping's curve")

    rms, floor = s["mean_rms_walk_1px"], s["full_rerender_walk_rms"]
    check(finite(rms) and finite(floor) and floor > 0, f"walk RMS {rms}, full re-render {floor}")
    # Full re-render renders every frame once at the impostors' sampling
    # rate: its error is the sampling noise every method shares, so no
    # method's error is far below it.
    check(rms > 0.5 * floor, f"walk RMS {rms} is below half the sampling noise {floor}")

    # The error budget: every path, its parts finite and non-negative, the
    # full render's part its sampling noise, the walk's shown RMS the
    # headline's, and the parts adding up (in quadrature) to the shown RMS
    # wherever each stage is worse than the one before.
    budgets = {b["path"]: b for b in s["error_budget"]}
    paths = set(s["profile"].get("paths", ["walk", "drive", "fly", "pan", "lookaround"]))
    check({"walk", "lookaround"} <= paths, f"the profile runs {sorted(paths)}, without the walk or the look-around")
    check(paths <= set(budgets), f"error_budget covers {sorted(budgets)}, not all of {sorted(paths)}")
    for name, b in budgets.items():
        parts = ["full_render_rms", "fresh_impostors_rms", "shown_rms", "sampling", "approximation", "reuse"]
        check(all(finite(b[k]) and b[k] >= 0 for k in parts), f"error budget of {name}: {b}")
        check(math.isclose(b["sampling"], b["full_render_rms"], rel_tol=1e-9), f"error budget of {name}: sampling is not the full render's RMS")
        if b["shown_rms"] >= b["fresh_impostors_rms"] >= b["full_render_rms"]:
            total = math.sqrt(b["sampling"] ** 2 + b["approximation"] ** 2 + b["reuse"] ** 2)
            check(math.isclose(total, b["shown_rms"], rel_tol=1e-6), f"error budget of {name}: parts give {total}, shown {b['shown_rms']}")
        # Reuse split into resampling (a sub-pixel turn, on a few frames)
        # and parallax, which add up to it in quadrature.
        split = ["fresh_on_resampling_frames_rms", "turned_impostors_rms", "resampling", "parallax"]
        check(all(finite(b[k]) and b[k] >= 0 for k in split), f"error budget of {name}: resampling split {b}")
        check(len(b["resampling_frames"]) >= 1, f"error budget of {name}: no frames for the resampling part")
        check(b["resampling"] <= b["reuse"] + 1e-9, f"error budget of {name}: resampling {b['resampling']} over reuse {b['reuse']}")
        check(math.isclose(math.hypot(b["resampling"], b["parallax"]), b["reuse"], rel_tol=1e-6, abs_tol=1e-9), f"error budget of {name}: resampling and parallax do not give reuse")
    check(math.isclose(budgets["walk"]["shown_rms"], rms, rel_tol=1e-9), f"the walk's budget shows {budgets['walk']['shown_rms']}, the headline {rms}")
    check(math.isclose(budgets["walk"]["full_render_rms"], floor, rel_tol=1e-9), "the walk's budget and the full re-render disagree")

    # The look-around path: an RMS like any path's, holes a fraction of
    # the frame, and the per-path rows agreeing with the headline keys.
    look = {r["path"]: r for r in s["reuse_against_eq4"]}.get("lookaround")
    check(look is not None, "reuse_against_eq4 has no lookaround row")
    check(finite(s["mean_rms_lookaround_1px"]) and s["mean_rms_lookaround_1px"] > 0, f"look-around RMS {s['mean_rms_lookaround_1px']}")
    check(math.isclose(look["mean_rms"], s["mean_rms_lookaround_1px"], rel_tol=1e-9), "look-around RMS disagrees with its row")
    m = s["missing_area_lookaround"]
    check(finite(m) and 0 <= m <= 1 and math.isclose(look["missing_area"], m, rel_tol=1e-9), f"look-around missing area {m}")
    # Without turn prediction: figures where the profile runs it, none where not.
    without = [s["mean_rms_lookaround_1px_no_turn_prediction"], s["missing_area_lookaround_no_turn_prediction"]]
    if s["profile"].get("lookaround_without_turns", True):
        check(all(finite(x) and x >= 0 for x in without), f"look-around without turn prediction: {without}")
    else:
        check(without == [None, None], f"look-around without turn prediction, which the profile does not run: {without}")

    # The renderer against Embree alone on the same rays: every texel asks
    # at least one closest hit; the replay's rate over those queries bounds
    # what a renderer that only traced could finish, and the fraction is
    # the measured rate over it. Past 1.5 the replay missed queries the
    # render made (a renderer cannot beat tracing alone by half again).
    b = s["embree_bound"]
    check(b["closest_per_pixel"] >= 1.0 and b["replayed_rays"] > 0, f"Embree queries per texel {b['closest_per_pixel']}, {b['replayed_rays']} replayed")
    check(finite(b["mpix_per_core_s"]) and b["mpix_per_core_s"] > 0 and s["impostor_mpix_per_core_s"] == b["mpix_per_core_s"], f"finished Mpix/s per core {b}")
    check(0 < s["embree_bound_fraction"] <= 1.5 and s["embree_bound_fraction"] == b["fraction"], f"Embree bound fraction {s['embree_bound_fraction']}")
    # Start-up: something rendered and sent, in a time the simulation or
    # the browser measured (the figures at the top are the source's).
    st = s["startup"]
    sim = st["simulated"]
    check(st["source"] in ("browser", "simulated"), f"startup source {st['source']}")
    check(sim["renders"] > 0 and sim["bytes"] > 0 and finite(sim["seconds"]) and sim["seconds"] > 0, f"simulated start-up {sim}")
    check(finite(s["startup_s"]) and s["startup_s"] > 0 and s["startup_bytes"] > 0, f"startup {s['startup_s']} s, {s['startup_bytes']} bytes")
    if st["source"] == "simulated":
        check(s["startup_s"] == sim["seconds"] and s["startup_bytes"] == sim["bytes"], "startup figures are not the simulation's")
        check(s["fps_ratio_200ms_latency"] is None and s.get("browser_skipped"), "no browser ran, yet an fps ratio or no reason")
    else:
        b = s["browser"]
        check(s["startup_s"] == b["startup_s"] and s["viewpoint_to_screen_ms_median"] == b["viewpoint_to_screen_ms_median"], "browser figures")
        check(finite(b["fps_0ms"]) and b["fps_0ms"] > 0 and math.isclose(b["fps_ratio_200ms_latency"], b["fps_200ms"] / b["fps_0ms"], rel_tol=1e-6), f"fps {b}")
    v = s["viewpoint_to_screen_sim_ms_median"]
    # At least the link's latency (30 ms), and within the path.
    check(finite(v) and 30 <= v < 60_000, f"simulated viewpoint to screen {v} ms")

    # The codec comparison: every codec over the same impostors, the
    # lossless ones adding nothing, raw the texels' own size, the gateway's
    # pick within its budget and never larger than zlib.
    table = {r["codec"]: r for r in s["codec_table"]}
    check(list(table) == CODECS, f"codec_table rows {list(table)}, expected {CODECS}")
    n = table["raw"]["impostors"]
    check(n > 0 and all(r["impostors"] == n for r in table.values()), f"codec_table rows over different impostors: {[r['impostors'] for r in table.values()]}")
    for name, r in table.items():
        check(all(finite(r[k]) and r[k] >= 0 for k in ["bytes_per_impostor", "added_rms_mean", "added_rms_max", "encode_ms_per_impostor"]), f"codec {name}: {r}")
        check(r["bytes_per_impostor"] > 0 and r["added_rms_mean"] <= r["added_rms_max"], f"codec {name}: {r}")
    check(all(table[c]["added_rms_max"] == 0 for c in LOSSLESS_CODECS), "a lossless codec added error")
    check(math.isclose(table["raw"]["compression_ratio"], 1.0), "raw is not the texels' size")
    auto = table["gateway-auto-rms-0.5"]
    check(auto["added_rms_max"] <= GATEWAY_MAX_RMS, f"the gateway's pick adds {auto['added_rms_max']} RMS, over its budget {GATEWAY_MAX_RMS}")
    check(auto["bytes_per_impostor"] <= table["zlib"]["bytes_per_impostor"], "the gateway's pick is larger than zlib")

    # H.264 video shipping: a sweep whose bytes grow and error falls with
    # bitrate, an equal-error point on it, and the ratios its figures give.
    v = s["video_shipping"]
    sweep = v["sweep"]
    check(len(sweep) >= 4 and all(finite(p["rms"]) and p["bytes_per_frame"] > 0 for p in sweep), f"H.264 sweep {sweep}")
    check(sweep[-1]["bytes_per_frame"] > sweep[0]["bytes_per_frame"] and sweep[-1]["codec_rms"] < sweep[0]["codec_rms"], "H.264: more bitrate gave no more bytes or no less error")
    check(finite(v["mbit_s_at_equal_error"]) and v["mbit_s_at_equal_error"] > 0, f"H.264 equal-error bitrate {v['mbit_s_at_equal_error']}")
    if v["equal_error_on_curve"]:
        check(math.isclose(v["rms_at_equal_error"], rms, rel_tol=1e-9), f"H.264 at equal error shows {v['rms_at_equal_error']}, the walk {rms}")
    check(math.isclose(s["bytes_ratio_vs_h264"], s["h264_bytes"] / walk["bytes"], rel_tol=1e-9), "bytes ratio vs H.264 is not h264_bytes / the walk's bytes")
    check(finite(s["render_time_ratio_vs_h264"]) and s["render_time_ratio_vs_h264"] > 0, f"render-time ratio vs H.264 {s['render_time_ratio_vs_h264']}")

    # The GPU model: a fit with positive coefficients that explains the
    # measured draw times, for each device measured.
    devices = s["gpu_model"].get("devices") or []
    check(devices, "gpu_model measured no device")
    for d in devices:
        for m in ["additive_model", "max_model"]:
            fit = d.get(m) or {}
            a, b, r = fit.get("alpha_s"), fit.get("beta_s"), fit.get("rms_relative")
            check(finite(a) and a > 0 and finite(b) and b > 0, f"{d.get('device')}: {m} alpha {a}, beta {b}")
            check(finite(r) and r < GPU_FIT_RMS_RELATIVE, f"{d.get('device')}: {m} fits with relative RMS {r}")

    if profile == "smoke":
        lo, hi = SMOKE_RATIO_RANGE
        check(lo <= time_ratio <= hi, f"render-time ratio {time_ratio:.3f} outside [{lo}, {hi}]")
        lo, hi = SMOKE_BYTES_RATIO_RANGE
        check(lo <= bytes_ratio <= hi, f"bytes ratio {bytes_ratio:.3f} outside [{lo}, {hi}]")
        lo, hi = SMOKE_RMS_RANGE
        check(lo * SMOKE_RMS <= rms <= hi * SMOKE_RMS, f"walk RMS {rms:.3f} outside [{lo}, {hi}] x today's {SMOKE_RMS}")

    for f in ["summary.md", "runs.csv", "pareto.svg", "bytes.svg", "error-over-time.svg"]:
        check((out / f).stat().st_size > 0, f"{out}/{f} is empty")
    runs = list((out / "runs").glob("*.csv"))
    check(len(runs) >= 5, f"{out}/runs holds {len(runs)} CSVs")
    print(
        f"{out}: walk RMS {rms:.3f} (sampling noise {floor:.3f}), render-time ratio {time_ratio:.2f}, bytes ratio {bytes_ratio:.2f}, "
        f"on the curve, Tables 1-2 match, GPU model fitted on {len(devices)} device(s); {len(runs)} run CSVs; "
        f"{len(table)} codecs over {n} impostors; H.264 at equal error {v['mbit_s_at_equal_error']:.3f} Mbit/s, bytes ratio {s['bytes_ratio_vs_h264']:.2f}"
    )


if __name__ == "__main__":
    main()
