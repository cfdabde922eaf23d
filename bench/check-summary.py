"""Checks a `trompe bench` output folder: the summary's keys and files."""
import json
import pathlib
import sys

out = pathlib.Path(sys.argv[1])
s = json.loads((out / "summary.json").read_text())
keys = ["render_time_ratio_vs_screen_shipping", "bytes_ratio_vs_screen_shipping", "mean_rms_walk_1px", "tables_1_2_match", "gpu_model"]
missing = [k for k in keys if k not in s]
assert not missing, f"{out}/summary.json lacks {missing}"
assert s["tables_1_2_match"] is True, f"eq. 3 and 4 against Tables 1 and 2: {s['tables_1_2_mismatches']}"
assert s["render_time_ratio_vs_screen_shipping"] > 0, s["render_time_ratio_vs_screen_shipping"]
assert 0 <= s["mean_rms_walk_1px"] < 255, s["mean_rms_walk_1px"]
for f in ["summary.md", "runs.csv", "pareto.svg", "bytes.svg", "error-over-time.svg"]:
    assert (out / f).stat().st_size > 0, f"{out}/{f} is empty"
runs = list((out / "runs").glob("*.csv"))
assert len(runs) >= 5, f"{out}/runs holds {len(runs)} CSVs"
print(f"{out}: summary.json has {', '.join(keys)}; {len(runs)} run CSVs, plots and summary.md")
