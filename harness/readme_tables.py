"""The generated tables of the documentation, so that it cannot drift from what `./build-fmu`
builds:

- the variable tables, from the packaged modelDescription.xml (itself generated from the Rust
  variable tables): EmbForceEstimator's inputs and outputs in README.md (`<!-- variables
  EmbForceEstimator -->` ... `<!-- end variables EmbForceEstimator -->`), its parameters in
  docs/estimator.md (`<!-- parameters EmbForceEstimator -->` ...), all of EmbPlant's in
  docs/plant.md (`<!-- variables EmbPlant -->` ...);
- the results table, from target/fmu/report/report.json (the calibration report of
  `emb-calibrate all`) and, for its preset rows, target/fmu/report/presets/NAME/report.json
  (the same on the plant preset NAME, calibrated on its own), in README.md between
  `<!-- results -->` and `<!-- end results -->`;
- the adaptive mode on the plant variants, from target/fmu/report/adaptive.md (`emb-calibrate
  adaptive --long`, run by `./build-fmu`): the whole table in docs/adaptive.md (`<!-- adaptive
  variants -->` ...), a selection of its rows in README.md (`<!-- adaptive -->` ...);
- the closed-loop table, from the fmpy co-simulations of `harness.closed_loop` (the force loop
  on the force sensor and on the estimate), in README.md between `<!-- closed-loop -->` and
  `<!-- end closed-loop -->`.

    python -m harness.readme_tables            prints every block
    python -m harness.readme_tables --check    exit status 1 and the stale names if a file lacks its current block
    python -m harness.readme_tables --write    rewrites the stale blocks in place

API: `DOCS` (block name -> file), `marked(name)` (the block with its markers), `stale()` (the
names whose file lacks the current block), `write()` (rewrites them; returns their names).
"""

import argparse
import json
import re
import sys
from pathlib import Path

from fmpy import read_model_description

from harness import closed_loop, cosim

ROOT = cosim.ROOT
FMUS = {"EmbForceEstimator": cosim.ESTIMATOR_FMU, "EmbPlant": cosim.PLANT_FMU}
REPORT_JSON = cosim.FMU_DIR / "report" / "report.json"
RESULTS = "results"
"""Name of the results block."""
CLOSED_LOOP = "closed-loop"
"""Name of the closed-loop block."""
ESTIMATOR_PARAMETERS = "parameters EmbForceEstimator"
"""Name of the block of the estimator's parameters."""
ADAPTIVE_VARIANTS = "adaptive variants"
ADAPTIVE = "adaptive"
"""Names of the adaptive mode's blocks: the whole table, the README's selection."""
ADAPTIVE_MD = cosim.FMU_DIR / "report" / "adaptive.md"
ADAPTIVE_ROWS = (
    ("nominal", "stepwise"),
    ("stiffness_scale 1.25", "stepwise"),
    ("encoder_offset +2 rad", "stepwise"),
    ("encoder_offset -2 rad", "stepwise"),
    ("friction_scale 2", "stepwise"),
    ("hot preset", "stepwise"),
    ("nominal", "downhill"),
)
"""(plant, profile) of the README's rows."""
ADAPTIVE_COLUMNS = 6
"""The README keeps the first columns: plant, profile, both single models, both modes."""
PRESETS = ("method-like", "hot", "worn")
"""The plant presets whose stepwise rows the results table gains (./build-fmu calibrates them)."""


def preset_report_json(name: str) -> Path:
    return cosim.FMU_DIR / "report" / "presets" / name / "report.json"

DOCS = {
    "EmbForceEstimator": ROOT / "README.md",
    ESTIMATOR_PARAMETERS: ROOT / "docs" / "estimator.md",
    "EmbPlant": ROOT / "docs" / "plant.md",
    RESULTS: ROOT / "README.md",
    ADAPTIVE: ROOT / "README.md",
    ADAPTIVE_VARIANTS: ROOT / "docs" / "adaptive.md",
    CLOSED_LOOP: ROOT / "README.md",
}
"""Which file holds which block."""

ORDER = {"input": 0, "output": 1, "parameter": 2}


# ------------------------------------------------------------------------ variable tables


def table(fmu: Path, causalities=tuple(ORDER)) -> str:
    """One Markdown row per variable of `causalities`: inputs, outputs, then parameters, each by
    value reference."""
    md = read_model_description(str(fmu))
    rows = [
        "| name | vr | causality | variability | type | unit | start | description |",
        "|---|---|---|---|---|---|---|---|",
    ]
    chosen = (v for v in md.modelVariables if v.causality in causalities)
    for v in sorted(chosen, key=lambda v: (ORDER[v.causality], v.valueReference)):
        start = "" if v.start is None else v.start
        description = (v.description or "").replace("|", "\\|")
        rows.append(
            f"| `{v.name}` | {v.valueReference} | {v.causality} | {v.variability} | {v.type} "
            f"| {v.unit or ''} | {start} | {description} |"
        )
    return "\n".join(rows)


# ------------------------------------------------------------------------ results table


def report(path: Path = REPORT_JSON) -> dict:
    """The calibration report of `./build-fmu` (report.json)."""
    return json.loads(cosim.require(path).read_text())


def _exp(x: float, digits: int) -> str:
    """`x` in exponent form with `digits` significant digits, written as Rust's `{:e}` does
    (`2.112e-4`, not `2.112e-04`)."""
    mantissa, exponent = f"{x:.{digits - 1}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def _recording(row: dict, full_names: bool) -> str:
    """The row's recording as the table names it: the profile without its origin prefix
    (`bench:stepwise` -> `stepwise`) unless `full_names`, marked when held out."""
    name = row["recording"] if full_names else re.sub(r"^[A-Za-z_-]+:", "", row["recording"])
    return f"{name} (held out)" if row["held_out"] else name


def results_table(rep: dict, full_names: bool = False, presets: dict | None = None) -> str:
    """The calibration result table, with the columns and number formats of the report's own
    Markdown (`Report::markdown` in calibration/src/report.rs); with `full_names` it equals the
    table at the top of report.md line for line. `presets` (name -> report) adds each preset's
    stepwise row, named `stepwise, NAME plant`."""
    method = rep.get("method_tuning") is not None
    header = (
        "| recording | samples | stiffness model [N] | torque balance model [N] | untuned filter [N] | GA-tuned filter [N] |"
    )
    if method:
        header += " GA, method's settings [N] | vs untuned | vs better model |"
        rule = "| --- |" + " ---: |" * 8
    else:
        header += " vs untuned | vs better model |"
        rule = "| --- |" + " ---: |" * 7
    lines = [header, rule]
    rows = [(r, _recording(r, full_names)) for r in rep["rows"]]
    for name, preset in (presets or {}).items():
        row = next(r for r in preset["rows"] if r["recording"].endswith(":stepwise"))
        rows.append((row, f"stepwise, {name} plant"))
    for r, label in rows:
        line = (
            f"| {label} | {r['samples']} | {r['stiffness']:.3f} | {r['torque_balance']:.3f} "
            f"| {r['untuned']:.3f} | {r['tuned']:.3f} |"
        )
        if method:
            m = r.get("method_settings")
            line += " |" if m is None else f" {m:.3f} |"
        line += f" {r['improvement_vs_untuned']:+.2f} % | {r['improvement_vs_best_model']:+.2f} % |"
        lines.append(line)
    return "\n".join(lines)


def results(rep: dict, presets: dict | None = None) -> str:
    """The results block: the table (with the preset rows of `presets`, name -> report), then
    the baked filter and torque balance settings."""
    t = rep["tuned"]
    q, r = t["process_noise"], t["measurement_noise"]
    tuning = rep.get("tuning")
    gain = f" (steady-state K = {_exp(tuning['steady_state_gain'], 3)})" if tuning else ""
    plant = rep.get("plant")
    if plant is None:
        bench = ""
    elif plant:
        bench = f" Virtual bench plant: the defaults with {', '.join(plant)}."
    else:
        bench = " Virtual bench plant: the defaults."
    named = ""
    if presets:
        named = (
            f" Rows `stepwise, NAME plant`: the plant preset plant/presets/NAME.json, identified and "
            f"GA-tuned on its own stepwise recording."
        )
    return (
        f"{results_table(rep, presets=presets)}\n\n"
        f"Baked: Q = {_exp(q, 4)} N², R = {_exp(r, 4)} N², Q/R = {_exp(q / r, 3)}{gain}, "
        f"standstill speed {t['torque_balance']['standstill_speed']:g} rad/s, "
        f"differentiator bandwidth {t['differentiator_bandwidth']:g} rad/s.{bench}{named}"
    )


# ------------------------------------------------------------------------ adaptive mode


def adaptive_table() -> list[str]:
    """The Markdown table lines of `emb-calibrate adaptive --long` as ./build-fmu wrote them."""
    return [line for line in cosim.require(ADAPTIVE_MD).read_text().splitlines() if line.startswith("|")]


def adaptive_selection(lines: list[str]) -> str:
    """The README's rows (ADAPTIVE_ROWS, in that order) and first columns of the whole table."""

    def cells(line):
        return [c.strip() for c in line.strip("|").split("|")][:ADAPTIVE_COLUMNS]

    rows = {tuple(cells(line)[:2]): cells(line) for line in lines[2:]}
    out = [cells(lines[0]), cells(lines[1])] + [rows[key] for key in ADAPTIVE_ROWS]
    return "\n".join("| " + " | ".join(c) + " |" for c in out)


# ------------------------------------------------------------------------ blocks


def _marker(name: str) -> str:
    return name if name in (RESULTS, CLOSED_LOOP, ESTIMATOR_PARAMETERS, ADAPTIVE, ADAPTIVE_VARIANTS) else f"variables {name}"


def begin(name: str) -> str:
    return f"<!-- {_marker(name)} -->"


def end(name: str) -> str:
    return f"<!-- end {_marker(name)} -->"


def content(name: str) -> str:
    """The current text of block `name`, freshly generated from the build's artefacts."""
    if name == RESULTS:
        return results(report(), {p: report(preset_report_json(p)) for p in PRESETS})
    if name == ADAPTIVE_VARIANTS:
        return "\n".join(adaptive_table())
    if name == ADAPTIVE:
        return adaptive_selection(adaptive_table())
    if name == CLOSED_LOOP:
        return closed_loop.paired_table(closed_loop.measure())
    if name == ESTIMATOR_PARAMETERS:
        return table(cosim.require(cosim.ESTIMATOR_FMU), ("parameter",))
    if name == "EmbForceEstimator":
        return table(cosim.require(FMUS[name]), ("input", "output"))
    return table(cosim.require(FMUS[name]))


def marked(name: str) -> str:
    """Block `name` between its markers, as DOCS[name] must hold it."""
    return f"{begin(name)}\n{content(name)}\n{end(name)}"


def stale() -> list[str]:
    """The names (of DOCS) whose file lacks the current block."""
    return [name for name, path in DOCS.items() if marked(name) not in path.read_text()]


def write(names=None) -> list[str]:
    """Rewrites the blocks `names` (default: the stale ones) in place between their markers;
    returns the names rewritten. A file without the pair of markers, or with it twice, is an
    error."""
    names = stale() if names is None else list(names)
    for name in names:
        path = DOCS[name]
        text = path.read_text()
        pattern = re.compile(re.escape(begin(name)) + r"\n.*?" + re.escape(end(name)), re.S)
        found = pattern.findall(text)
        if len(found) != 1:
            raise ValueError(f"{path}: expected one '{begin(name)}' ... '{end(name)}' pair, found {len(found)}")
        path.write_text(pattern.sub(lambda _: marked(name), text))
    return names


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m harness.readme_tables", description=__doc__.split("\n\n")[0])
    action = parser.add_mutually_exclusive_group()
    action.add_argument("--check", action="store_true", help="exit 1 if a file lacks its current block")
    action.add_argument("--write", action="store_true", help="rewrite the stale blocks in place")
    args = parser.parse_args(argv)
    if args.write:
        for name in write():
            print(f"rewrote {name} in {DOCS[name].relative_to(ROOT)}")
        return 0
    if args.check:
        names = stale()
        for name in names:
            print(f"stale: {name} in {DOCS[name].relative_to(ROOT)}")
        return 1 if names else 0
    print("\n\n".join(marked(name) for name in DOCS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
