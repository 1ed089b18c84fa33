"""The stability cases' figures, from the tests themselves: runs ``tests/test_stability.py`` (on
every device present) and tabulates what each case recorded with ``record_property`` (dt used,
energy change, deepest overlap, drift, ...) beside its outcome.

    python -m benchmarks.stability_table [--out benchmarks/results/stability] [-k EXPR]
    python -m benchmarks.stability_table --from-junit REPORT.xml   # tabulate a run made already

``--from-junit`` reads the JUnit XML of a pytest run that included ``tests/test_stability.py`` (with
``-o junit_family=xunit1``, as ``benchmarks/gpu_batch.sh tests-parallel`` writes it) instead of running it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _value(text: str):
    try:
        return json.loads(text)
    except (json.JSONDecodeError, TypeError):
        try:
            return float(text)
        except (TypeError, ValueError):
            return text


def collect(junit_path: str, module: str | None = None) -> list[dict]:
    """One row per test case of a JUnit XML report: name, outcome and recorded properties (only the
    cases whose class name ends in ``module``, when given)."""
    rows = []
    for case in ET.parse(junit_path).getroot().iter("testcase"):
        if module is not None and not case.get("classname", "").endswith(module):
            continue
        outcome = "passed"
        for tag in ("failure", "error", "skipped"):
            node = case.find(tag)
            if node is not None:
                outcome = (
                    "xfailed"
                    if tag == "skipped" and "xfail" in (node.get("type", "") + node.get("message", ""))
                    else tag
                )
        props = {p.get("name"): _value(p.get("value")) for p in case.iter("property")}
        rows.append(
            {"test": case.get("name"), "outcome": outcome, "figures": props, "time_s": float(case.get("time", 0.0))}
        )
    return rows


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def markdown(result: dict) -> str:
    lines = [
        f"## Stability cases, {result['python']} / Warp {result['warp']} ({result['platform']})",
        "",
        f"`{result['command']}`",
        "",
        "| case | outcome | figures |",
        "|---|---|---|",
    ]
    for r in result["rows"]:
        figs = ", ".join(f"{k} {_fmt(v)}" for k, v in r["figures"].items()) or "–"
        lines.append(f"| `{r['test']}` | {r['outcome']} | {figs} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default="benchmarks/results/stability")
    p.add_argument("-k", default=None, help="pytest -k expression (default: every case)")
    p.add_argument("--from-junit", default=None, metavar="XML", help="tabulate this pytest JUnit report instead")
    args = p.parse_args(argv)
    import platform

    import warp as wp

    if args.from_junit:
        rows = collect(args.from_junit, module="test_stability")
        if not rows:
            raise SystemExit(f"--from-junit {args.from_junit}: the report holds no test_stability case")
        exit_code = None
        command = "pytest tests/test_stability.py --junitxml=... (tabulated by --from-junit)"
    else:
        exit_code, rows = _run_pytest(args.k)
        command = "python -m benchmarks.stability_table" + (f" -k {args.k!r}" if args.k else "")
    devices = sorted({r["test"].split("[")[1].split("-")[0].rstrip("]") for r in rows if "[" in r["test"]})
    result = {
        "python": platform.python_version(),
        "warp": wp.config.version,
        "platform": platform.platform(),
        "devices": devices,
        "pytest_exit_code": exit_code,
        "rows": rows,
        "command": command,
    }
    os.makedirs(args.out, exist_ok=True)
    tag = "_".join(d.replace(":", "") for d in devices) or "none"
    with open(os.path.join(args.out, f"stability_{tag}.json"), "w") as f:
        json.dump(result, f, indent=1)
    with open(os.path.join(args.out, f"stability_{tag}.md"), "w") as f:
        f.write(markdown(result))
    print(markdown(result))
    return 0 if exit_code in (0, None) and all(r["outcome"] != "failure" for r in rows) else 1


def _run_pytest(k: str | None) -> tuple[int, list[dict]]:
    """Runs tests/test_stability.py (cases matching ``k``) and returns its exit code and rows."""
    with tempfile.TemporaryDirectory() as tmp:
        junit = os.path.join(tmp, "stability.xml")
        cmd = [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            os.path.join(ROOT, "tests", "test_stability.py"),
            f"--junitxml={junit}",
            "-o",
            "junit_family=xunit1",
        ] + (["-k", k] if k else [])
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        print(done.stdout[-2000:])
        rows = collect(junit)
    return done.returncode, rows


if __name__ == "__main__":
    sys.exit(main())
