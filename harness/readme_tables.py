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
  `<!-- end closed-loop -->`, and from the same runs the README's ratio of the two loops' RMSE
  on random (`<!-- random rmse ratio -->` ..., inline);
- the loop on the estimate with one step more of delay, from the fmpy co-simulations of
  `harness.closed_loop.measure_jacobi`, in docs/compatibility.md (`<!-- jacobi loop -->` ...);
- the sensor faults on the loop closed on the estimate, from the fmpy co-simulations of
  `harness.closed_loop.measure_faults`: the table (`<!-- fault closed loop -->` ...) and the
  fault-free run's figures (`<!-- fault-free closed loop -->` ..., inline) in docs/faults.md;
- the sensor faults, from target/fmu/report/faults.md and faults.json (`emb-calibrate faults`,
  run by `./build-fmu`): the detection table (`<!-- fault detection -->` ...), the fallback
  figures (`<!-- fault fallback -->` ...) and the false-alarm count (`<!-- false alarms -->`
  ..., inline) in docs/faults.md, the README's summary table (`<!-- faults -->` ...);
- the identification on the virtual bench, from target/fmu/report/report.json: the
  identified contact angle and friction (`<!-- identified -->` ..., inline) and the
  standstill-speed and bandwidth candidates (`<!-- identification candidates -->` ...) in
  docs/calibration.md;
- the communication steps, from target/fmu/report/steps.md and steps.json (`emb-calibrate
  steps`, run by `./build-fmu`; tests/test_comm_step.py checks them against fmpy): the tables in
  docs/estimator.md (`<!-- steps -->` ..., `<!-- step blends -->` ...), the README's figures
  (`<!-- step figures -->` ..., inline).

A block is on lines of its own between its markers; an inline block (INLINE) is one line of
text between its markers inside a paragraph.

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
RMSE_RATIO = "random rmse ratio"
"""Names of the closed-loop blocks: the table, the ratio of the RMSE on random."""
RATIO_PROFILE = "random"
"""The profile whose RMSE ratio the README states."""
FAULT_LOOP = "fault closed loop"
FAULT_FREE_LOOP = "fault-free closed loop"
"""Names of docs/faults.md's blocks of the faults on the loop closed on the estimate: the
table, the fault-free figures."""
ESTIMATOR_PARAMETERS = "parameters EmbForceEstimator"
"""Name of the block of the estimator's parameters."""
ADAPTIVE_VARIANTS = "adaptive variants"
ADAPTIVE = "adaptive"
"""Names of the adaptive mode's blocks: the whole table, the README's selection."""
ADAPTIVE_MD = cosim.FMU_DIR / "report" / "adaptive.md"
ADAPTIVE_ROWS = (
    ("nominal", "stepwise"),
    ("stiffness_scale 1.25", "stepwise"),
    ("encoder_offset -2 rad", "stepwise"),
    ("friction_scale 2", "stepwise"),
    ("hot preset", "stepwise"),
    ("nominal", "downhill"),
    ("knock_back_probability 1", "city"),
)
"""(plant, profile) of the README's rows."""
ADAPTIVE_COLUMNS = 6
"""The README keeps the first columns: plant, profile, both single models, both modes."""
FAULTS = "faults"
FAULT_DETECTION = "fault detection"
FAULT_FALLBACK = "fault fallback"
FALSE_ALARMS = "false alarms"
"""Names of the sensor-fault blocks: the README's table; docs/faults.md's detection table,
fallback figures and false-alarm count."""
FAULTS_MD = cosim.FMU_DIR / "report" / "faults.md"
FAULTS_JSON = cosim.FMU_DIR / "report" / "faults.json"
STEPS = "steps"
STEP_BLENDS = "step blends"
STEP_FIGURES = "step figures"
"""Names of the communication-step blocks: docs/estimator.md's tables (the fused RMSE, the
best fixed blends), the README's figures."""
STEPS_MD = cosim.FMU_DIR / "report" / "steps.md"
STEPS_JSON = cosim.FMU_DIR / "report" / "steps.json"
JACOBI = "jacobi loop"
"""Name of the block of the loop on the estimate with one step more of delay."""
IDENTIFIED = "identified"
CANDIDATES = "identification candidates"
"""Names of the identification blocks of docs/calibration.md: the identified constants, the
standstill-speed and bandwidth candidates."""
INLINE = {FALSE_ALARMS, STEP_FIGURES, RMSE_RATIO, FAULT_FREE_LOOP, IDENTIFIED}
"""The blocks that are one line of text inside a paragraph."""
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
    RMSE_RATIO: ROOT / "README.md",
    FAULTS: ROOT / "README.md",
    FAULT_DETECTION: ROOT / "docs" / "faults.md",
    FAULT_FALLBACK: ROOT / "docs" / "faults.md",
    FALSE_ALARMS: ROOT / "docs" / "faults.md",
    FAULT_LOOP: ROOT / "docs" / "faults.md",
    FAULT_FREE_LOOP: ROOT / "docs" / "faults.md",
    STEPS: ROOT / "docs" / "estimator.md",
    STEP_BLENDS: ROOT / "docs" / "estimator.md",
    STEP_FIGURES: ROOT / "README.md",
    IDENTIFIED: ROOT / "docs" / "calibration.md",
    CANDIDATES: ROOT / "docs" / "calibration.md",
    JACOBI: ROOT / "docs" / "compatibility.md",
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


def identified(rep: dict) -> str:
    """The identified contact angle and friction half-band of report.json."""
    t = rep["tuned"]
    tb = t["torque_balance"]
    return (
        f"contact angle {t['stiffness']['contact_angle']:.3f} rad, "
        f"`Tf0 = {_exp(tb['friction_torque'], 4)} N m`, `Tf1 = {_exp(tb['friction_load_coefficient'], 4)} N m/N`"
    )


def candidates(rep: dict) -> str:
    """The two rounds of report.json's candidates as two tables, the GA-tuned RMSE against the
    force sensor on the tuning recording (the least in bold): the standstill speeds at the
    first bandwidth tried, then the bandwidths at the chosen standstill speed."""
    tried = rep["candidates"]
    first = tried[0]["bandwidth"]
    chosen = rep["tuned"]["torque_balance"]["standstill_speed"]
    best = min(c["tuned"] for c in tried)

    def rows(cells: list, key: str, label: str) -> list[str]:
        cells = sorted(cells, key=lambda c: c[key])
        tuned = (f"**{c['tuned']:.3f}**" if c["tuned"] == best else f"{c['tuned']:.3f}" for c in cells)
        return [
            f"| {label} | " + " | ".join(f"{c[key]:g}" for c in cells) + " |",
            "| --- |" + " ---: |" * len(cells),
            "| torque balance model [N] | " + " | ".join(f"{c['torque_balance']:.1f}" for c in cells) + " |",
            "| GA-tuned filter [N] | " + " | ".join(tuned) + " |",
        ]

    speeds = [c for c in tried if c["bandwidth"] == first]
    bandwidths = [c for c in tried if c["standstill_speed"] == chosen]
    return "\n".join(
        rows(speeds, "standstill_speed", f"standstill speed [rad/s] at {first:g} rad/s")
        + [""]
        + rows(bandwidths, "bandwidth", f"bandwidth [rad/s] at {chosen:g} rad/s")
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


# ------------------------------------------------------------------------ sensor faults


def _table_lines(path: Path, nth: int = 0) -> list[str]:
    """The Markdown table lines of a report file of ./build-fmu (its `nth` table, from 0)."""
    tables, table = [], []
    for line in cosim.require(path).read_text().splitlines() + [""]:
        if line.startswith("|"):
            table.append(line)
        elif table:
            tables.append(table)
            table = []
    return tables[nth]


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.1f}"


def _delays(rows: list[dict]) -> str:
    """The 0.2 ms detection delays of `rows` as one cell: a value, a range, or missed."""
    found = [r["cells"][0]["delay"] for r in rows]
    if all(d is None for d in found):
        return "missed"
    values = sorted(d for d in found if d is not None)
    span = f"{_ms(values[0])} ms" if _ms(values[0]) == _ms(values[-1]) else f"{_ms(values[0])}-{_ms(values[-1])} ms"
    return span if len(values) == len(found) else f"{span}, missed"


FAULT_COLUMNS = (
    ("current stuck / zero", (lambda r: r["kind"] in ("CurrentStuck", "CurrentZero"),)),
    ("current NaN", (lambda r: r["kind"] == "CurrentNan",)),
    ("±2 A offset", (lambda r: r["kind"] == "CurrentOffset",)),
    ("gain ×0.8 / ×1.2", (lambda r: r["kind"] == "CurrentGain" and r["magnitude"] < 1, lambda r: r["kind"] == "CurrentGain" and r["magnitude"] > 1)),
    ("encoder jump ±1 rad", (lambda r: r["kind"] == "EncoderJump",)),
    ("encoder frozen, moving", (lambda r: r["kind"] == "EncoderStuck" and r["target"] is not None,)),
)
"""The README's columns: (header, the rows of each part of the cell, parts joined by " / ")."""


def faults_report() -> dict:
    """faults.json of `emb-calibrate faults` (./build-fmu)."""
    return json.loads(cosim.require(FAULTS_JSON).read_text())


def false_alarms(rep: dict) -> str:
    """docs/faults.md's count: "none in N fault-free runs", or in how many of them."""
    runs = rep["fault_free"]
    alarms = [r["run"] for r in runs if r["alarms"] > 0]
    if not alarms:
        return f"none in {len(runs)} fault-free runs"
    return f"in {len(alarms)} of {len(runs)} fault-free runs ({'; '.join(alarms)})"


def faults_table(rep: dict) -> str:
    """The README's table: target and measured delay at 0.2 ms per group of faults, and the
    fault-free runs."""
    header, target, measured = ["fault"], ["target"], ["measured"]
    for name, parts in FAULT_COLUMNS:
        groups = [[r for r in rep["detection"] if part(r)] for part in parts]
        targets = {r["target"] for g in groups for r in g}
        assert len(targets) == 1 and None not in targets, (name, targets)
        header.append(name)
        target.append(f"{targets.pop() * 1e3:.0f} ms")
        measured.append(" / ".join(_delays(g) for g in groups))
    runs = rep["fault_free"]
    alarms = sum(1 for r in runs if r["alarms"] > 0)
    header.append(f"fault-free, {len(runs)} runs")
    target.append("no alarm")
    measured.append("none" if alarms == 0 else f"alarms in {alarms}")
    rule = "|" + "---|" * len(header)
    return "\n".join(["| " + " | ".join(header) + " |", rule] + ["| " + " | ".join(c) + " |" for c in (target, measured)])


def fault_fallback(rep: dict) -> str:
    """docs/faults.md's fallback paragraph: the RMSE ratios, the recovery after the fault."""
    by_kind = {r["kind"]: r for r in rep["fallback"]}
    ratio = lambda kind: f"{by_kind[kind]['rmse_ratio']:.3f}"
    cleared = [by_kind[k] for k in ("CurrentStuck", "CurrentNan", "CurrentZero")]
    times = sorted({_ms(r["cleared_after"]) if r["cleared_after"] is not None else "never" for r in cleared})
    worst = max(r["worst_difference"] for r in cleared)
    offset = by_kind["CurrentOffset"]
    after = rep["fallback_after"] * 1e3
    offset_cleared = (
        f"`fault_status` still set {after:.0f} ms after the offset cleared (the end of the run)"
        if offset["cleared_after"] is None
        else f"`fault_status` 0 {_ms(offset['cleared_after'])} ms after the offset cleared"
    )
    return (
        f"**Fallback** ({rep['fallback_step'] * 1e3:g} ms, stepwise): fused RMSE over the fault / stiffness "
        f"model's RMSE, stuck current 0.3 s in the apply {ratio('CurrentStuck')}, NaN {ratio('CurrentNan')}, "
        f"zero {ratio('CurrentZero')}, +2 A offset from its detection on {ratio('CurrentOffset')} (target at most "
        f"1.1). After a stuck, NaN or zero current clears, `fault_status` is 0 {' / '.join(times)} ms later, and "
        f"from 100 ms after the clearing the fused estimate differs from the estimator's alone on the same inputs "
        f"by at most {worst * 100:.2f} % of the force (at least 1 kN; target 5 %). An offset's verdict is renewed only by "
        f"the next free motions of both directions: here {offset_cleared}, the fused estimate up to "
        f"{offset['worst_difference'] * 100:.0f} % from the estimator's alone in the meantime (the stiffness model)."
        + encoder_fallback(rep["encoder_fallback"])
    )


def encoder_fallback(runs: list) -> str:
    """The frozen encoder's fallback: fused and estimator-alone RMSE per case at each step."""
    steps = sorted({r["step"] for r in runs})
    at = " / ".join(f"{s * 1e3:g}" for s in steps)
    cases = []
    for case in dict.fromkeys(r["case"] for r in runs):
        by_step = {r["step"]: r for r in runs if r["case"] == case}
        fused = " / ".join(f"{by_step[s]['rmse']:.0f}" for s in steps)
        alone = " / ".join(f"{by_step[s]['alone_rmse']:.0f}" for s in steps)
        cases.append(f"{case} {fused} N (the estimator alone on the frozen angle {alone} N)")
    return (
        f" A frozen encoder (stepwise, the plant's loop hunting on the frozen angle), from its detection, "
        f"fused RMSE at {at} ms: " + "; ".join(cases) + "."
    )


# ------------------------------------------------------------------------ communication steps


def steps_report() -> dict:
    """steps.json of `emb-calibrate steps` (./build-fmu)."""
    return json.loads(cosim.require(STEPS_JSON).read_text())


def step_figures(rep: dict) -> str:
    """The README's figures: the fused RMSE on stepwise at 0.2, 1 and 2 ms, on abs at 0.2 and
    1 ms."""
    rows = {r["profile"]: r["cells"] for r in rep["rows"]}
    at = lambda profile, case: f"{rows[profile][rep['cases'].index(case)]['fused']:.1f} N at {case}"
    return (
        f"Fused RMSE, stepwise: {at('stepwise', '0.2 ms')}, {at('stepwise', '1 ms')}, {at('stepwise', '2 ms')}; "
        f"abs: {at('abs', '0.2 ms')}, {at('abs', '1 ms')}."
    )


# ------------------------------------------------------------------------ blocks

NAMED = {
    RESULTS,
    CLOSED_LOOP,
    RMSE_RATIO,
    ESTIMATOR_PARAMETERS,
    ADAPTIVE,
    ADAPTIVE_VARIANTS,
    FAULTS,
    FAULT_DETECTION,
    FAULT_FALLBACK,
    FALSE_ALARMS,
    FAULT_LOOP,
    FAULT_FREE_LOOP,
    STEPS,
    STEP_BLENDS,
    STEP_FIGURES,
    IDENTIFIED,
    CANDIDATES,
    JACOBI,
}
"""The blocks whose marker is their name (the variable tables' is `variables NAME`)."""


def _marker(name: str) -> str:
    return name if name in NAMED else f"variables {name}"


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
    if name == FAULTS:
        return faults_table(faults_report())
    if name == FAULT_DETECTION:
        return "\n".join(_table_lines(FAULTS_MD))
    if name == FAULT_FALLBACK:
        return fault_fallback(faults_report())
    if name == FALSE_ALARMS:
        return false_alarms(faults_report())
    if name == STEPS:
        return "\n".join(_table_lines(STEPS_MD))
    if name == STEP_BLENDS:
        return "\n".join(_table_lines(STEPS_MD, 1))
    if name == STEP_FIGURES:
        return step_figures(steps_report())
    if name == JACOBI:
        return closed_loop.table(closed_loop.measure_jacobi())
    if name == IDENTIFIED:
        return identified(report())
    if name == CANDIDATES:
        return candidates(report())
    if name == CLOSED_LOOP:
        return closed_loop.paired_table(closed_loop.measure())
    if name == RMSE_RATIO:
        return f"{closed_loop.rmse_ratio(closed_loop.measure(), RATIO_PROFILE):.1f}"
    if name == FAULT_LOOP:
        return closed_loop.fault_table(closed_loop.measure_faults())
    if name == FAULT_FREE_LOOP:
        return closed_loop.fault_free(closed_loop.measure_faults())
    if name == ESTIMATOR_PARAMETERS:
        return table(cosim.require(cosim.ESTIMATOR_FMU), ("parameter",))
    if name == "EmbForceEstimator":
        return table(cosim.require(FMUS[name]), ("input", "output"))
    return table(cosim.require(FMUS[name]))


def marked(name: str) -> str:
    """Block `name` between its markers, as DOCS[name] must hold it."""
    if name in INLINE:
        return f"{begin(name)}{content(name)}{end(name)}"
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
        if name in INLINE:
            pattern = re.compile(re.escape(begin(name)) + r"[^\n]*?" + re.escape(end(name)))
        else:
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
