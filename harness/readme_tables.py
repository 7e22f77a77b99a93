"""The README's variable tables, generated from the packaged modelDescription.xml (itself
generated from the Rust variable tables), so the README cannot drift from the FMUs.

    python -m harness.readme_tables     prints both tables in Markdown
"""

from pathlib import Path

from fmpy import read_model_description

from harness import cosim

FMUS = {"EmbForceEstimator": cosim.ESTIMATOR_FMU, "EmbPlant": cosim.PLANT_FMU}
ORDER = {"input": 0, "output": 1, "parameter": 2}


def table(fmu: Path) -> str:
    """One Markdown row per variable: inputs, outputs, then parameters, each by value reference."""
    md = read_model_description(str(fmu))
    rows = [
        "| name | vr | causality | variability | type | unit | start | description |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v in sorted(md.modelVariables, key=lambda v: (ORDER[v.causality], v.valueReference)):
        start = "" if v.start is None else v.start
        description = (v.description or "").replace("|", "\\|")
        rows.append(
            f"| `{v.name}` | {v.valueReference} | {v.causality} | {v.variability} | {v.type} "
            f"| {v.unit or ''} | {start} | {description} |"
        )
    return "\n".join(rows)


def marked(name: str) -> str:
    """The table of FMU `name` between the markers the README holds it in."""
    return f"<!-- variables {name} -->\n{table(cosim.require(FMUS[name]))}\n<!-- end variables {name} -->"


def main() -> None:
    print("\n\n".join(marked(name) for name in FMUS))


if __name__ == "__main__":
    main()
