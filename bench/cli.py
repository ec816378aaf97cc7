"""The ``meshmark`` command line. User errors exit 2 with one line on stderr and no traceback."""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

from watermark.errors import ConfigError, MeshmarkError


def _write_record(path: Path, record: dict) -> None:
    """The record holds the stego-key and payload: owner-only permissions, atomic write."""
    from .results import atomic_write
    from .config import stable_json

    atomic_write(path, json.dumps(json.loads(stable_json(record)), indent=1) + "\n", mode=0o600)


def _read_record(path: str) -> dict:
    try:
        with open(path) as fh:
            rec = json.load(fh)
    except OSError as exc:
        raise MeshmarkError(f"{path}: cannot read record: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise MeshmarkError(f"{path}: record is not valid JSON: {exc.msg} (line {exc.lineno})") from None
    if not isinstance(rec, dict) or "method" not in rec:
        raise MeshmarkError(f"{path}: not a meshmark record (no 'method')")
    return rec


def cmd_run(args) -> int:
    from .config import load_config
    from .results import atomic_write, git_revision, rows_to_csv, write_manifest
    from .runner import check_output_dir, execute, make_plan
    from .store import package_version

    cfg_path = Path(args.config)
    cfg, text = load_config(cfg_path)
    plan = make_plan(cfg, cfg_path)
    models = plan.models
    out = Path(args.out or cfg.output)
    try:
        check_output_dir(out)
    except MeshmarkError as exc:
        if args.out:
            raise
        raise ConfigError(f"{cfg_path}: output: {exc}") from None
    jobs = args.jobs or cfg.workers
    scheduler = getattr(args, "scheduler", None)
    executor = "dask" if scheduler else None
    print(f"{cfg.name}: {len(plan.groups)} embeddings, {plan.n_cells} cells, {jobs} job(s) -> {out}", file=sys.stderr)
    t0 = time.perf_counter()
    rows = execute(plan, cfg, jobs, progress=not args.quiet, out=out, fresh=getattr(args, "fresh", False),
                   executor=executor, scheduler=scheduler, threads=getattr(args, "threads", None))
    elapsed = time.perf_counter() - t0
    stats = execute.last_stats
    if stats.get("reused_cells"):
        print(f"{stats['reused_cells']} cell(s) already in {out / 'cells'} (--fresh runs them again); "
              f"ran {stats['run_cells']} cell(s) in {stats['embeddings']} embedding(s)", file=sys.stderr)
    csv_text = rows_to_csv(rows)
    report_key = {"results_sha256": hashlib.sha256(csv_text.encode()).hexdigest(), "plots": cfg.plots,
                  "version": package_version(), "git_revision": git_revision()}
    current = _current_report(out, report_key) if stats.get("run_cells") == 0 else None
    if current is None:  # a resumed run that ran nothing and finds its CSV and report in place skips both
        atomic_write(out / "results.csv", csv_text)
    n_err = sum(r.get("status") != "ok" for r in rows)
    summary = {"cells": len(rows), "errors": n_err, "embeddings": len(plan.groups),
               "reused_cells": stats.get("reused_cells", 0)}
    if current is not None:
        report = current
    else:
        written = _tables_and_plots(out / "results.csv", out, plots=cfg.plots)
        report = dict(report_key, files=sorted(str(p.relative_to(out)) for p in written))
    write_manifest(out / "manifest.json", cfg.model_dump(mode="json"), text, cfg_path, models, summary,
                   report=report)
    if current is not None:
        print(f"{out / 'results.csv'}: {len(rows)} rows, {n_err} errors; unchanged, and so is its report", file=sys.stderr)
    else:
        print(f"wrote {out / 'results.csv'}: {len(rows)} rows, {n_err} errors, {elapsed:.1f} s", file=sys.stderr)
    if not args.quiet:
        _print_summary(out / "results.csv")
    if n_err:
        first = next(r for r in rows if r.get("status") != "ok")
        print(f"{n_err} cell(s) failed; first: {first.get('attack')} {first.get('level')}: {first.get('error')}",
              file=sys.stderr)
        return 1
    return 0


def _current_report(out: Path, key: dict) -> dict | None:
    """The manifest's ``report`` entry when ``out`` holds this very CSV and the report made from
    it (same CSV bytes, plots setting, meshmark version and git revision; every file present),
    else None."""
    try:
        report = json.loads((out / "manifest.json").read_text()).get("report")
        on_disk = hashlib.sha256((out / "results.csv").read_bytes()).hexdigest()
    except (OSError, ValueError, AttributeError):  # no manifest or CSV, not JSON, not an object
        return None
    if not isinstance(report, dict) or any(report.get(k) != v for k, v in key.items()):
        return None
    files = report.get("files")
    if on_disk != key["results_sha256"] or not isinstance(files, list):
        return None
    return report if all((out / f).is_file() for f in files) else None


def _tables_and_plots(csv_path: Path, out: Path, plots: bool = True) -> list[Path]:
    """The full report (``bench.report``) of a results CSV, written into ``out``."""
    from .report import write_report

    return write_report(csv_path, out, plots=plots)


def _print_summary(csv_path: Path) -> None:
    import pandas as pd

    from .report import prepare, robustness
    from .results import read_results
    from .stats import h1_rows

    t, _ = robustness(prepare(h1_rows(read_results(csv_path))), score="rho")
    if t.empty:
        return
    with pd.option_context("display.max_rows", 500, "display.width", 200, "display.max_colwidth", 60):
        print(t.to_string(index=False, float_format=lambda x: f"{x:.3f}"))


def cmd_compare(args) -> int:
    from .compare import compare_files

    report = compare_files(args.baseline, args.new, rho_tol=args.rho_tol, ber_tol=args.ber_tol)
    print(report.format(max_rows=args.max_rows))
    return 0 if report.ok else 1


def cmd_plot(args) -> int:
    csv_path = Path(args.results)
    out = Path(args.out) if args.out else csv_path.parent
    for p in _tables_and_plots(csv_path, out):
        print(p)
    return 0


def cmd_report(args) -> int:
    from .report import write_report

    src = Path(args.dir)
    csv_path = src if src.is_file() else src / "results.csv"
    if not csv_path.is_file():
        raise MeshmarkError(f"{src}: no results.csv here (write one with `meshmark run CONFIG --out {src}`)")
    out = Path(args.out) if args.out else csv_path.parent / "report"
    for p in write_report(csv_path, out, plots=not args.no_plots):
        print(p)
    return 0


def _describe(params) -> list[str]:
    lines = []
    for p in params:
        unit = f" [{p.unit}]" if p.unit else ""
        lines.append(f"    {p.name}{unit} = {p.default!r}  ({p.describe_range()}): {p.doc}")
    return lines


def cmd_attacks(args) -> int:
    from attacks import list_attacks

    for a in list_attacks():
        first = a.doc.splitlines()[0] if a.doc else ""
        print(f"{a.name}  (family {a.family}{', random' if a.random else ''}): {first}")
        print("\n".join(_describe(a.params)))
    return 0


def cmd_methods(args) -> int:
    from watermark.base import METHODS, get_method

    get_method("average_normal")  # loads the registry
    for name in sorted(METHODS):
        m = METHODS[name]
        print(f"{name}  ({'blind' if m.blind else 'non-blind'}): {m.summary}")
        print("\n".join(_describe(m.params)))
    return 0


def cmd_embed(args) -> int:
    from watermark.base import get_method
    from watermark.mesh import load_mesh, save_mesh
    from watermark.params import parse_cli_params

    mesh = load_mesh(args.mesh)
    method = get_method(args.method)
    wm, record = method.embed(mesh, args.key, **parse_cli_params(args.param))
    out = Path(args.out)
    rec_path = Path(args.record) if args.record else out.with_suffix(".json")
    if rec_path.resolve() == out.resolve():
        raise MeshmarkError(f"{out}: the record and the mesh would be the same file")
    save_mesh(wm, out)
    _write_record(rec_path, record)
    print(json.dumps({"mesh": str(out), "record": str(rec_path), "method": method.name,
                      "n_vertices": wm.n_vertices}))
    return 0


def cmd_extract(args) -> int:
    from watermark.base import get_method
    from watermark.mesh import load_mesh

    record = _read_record(args.record)
    method = get_method(record["method"])
    tested = load_mesh(args.tested)
    original = load_mesh(args.original) if args.original else None
    res = method.extract(tested, record, original)
    print(json.dumps(res.to_dict()))
    return 0


def cmd_attack(args) -> int:
    from attacks import apply_attack
    from watermark.mesh import load_mesh, save_mesh
    from watermark.params import parse_cli_params

    mesh = load_mesh(args.mesh)
    out = apply_attack(args.name, mesh, args.seed, **parse_cli_params(args.param))
    save_mesh(out, args.out)
    print(json.dumps({"mesh": str(args.out), "n_vertices": out.n_vertices, "n_faces": out.n_faces}))
    return 0


def cmd_distortion(args) -> int:
    from watermark.mesh import load_mesh

    from .metrics import measure

    a, b = load_mesh(args.original), load_mesh(args.other)
    values = measure(["mrms", "hausdorff"], a, b)
    if args.msdm2 or args.local_ply:
        from .metrics.msdm2 import msdm2

        res = msdm2(b.vertices, b.faces, a.vertices, a.faces)  # symmetric; local_x: OTHER on ORIGINAL
        values["msdm2"] = float(res["msdm2"])
        if args.local_ply:
            from .localmap import write_scalar_ply

            write_scalar_ply(b, res["local_x"], args.local_ply, name="msdm2")
            values["local_ply"] = str(args.local_ply)
    print(json.dumps(values))
    return 0


def cmd_paper(args) -> int:
    from .paper import run_ablation, run_paper

    if args.ablation:
        written = run_ablation(args.config, args.out or "results/ablation", jobs=args.jobs, progress=not args.quiet)
    else:
        written = run_paper(args.config, args.out or "results/paper-figures", quick=args.quick, jobs=args.jobs,
                            progress=not args.quiet)
    for path in written:
        print(path)
    return 0


def _count(text: str) -> int:
    """A command-line count: an integer in [1, 256]."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 1 <= n <= 256:
        raise argparse.ArgumentTypeError(f"must be in [1, 256], got {n}")
    return n


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="meshmark", description="Robustness benchmark for 3D mesh watermarking")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a sweep from a YAML config")
    r.add_argument("config")
    r.add_argument("--out", help="output folder (default: the config's 'output')")
    r.add_argument("--jobs", type=_count, help="worker processes (default: the config's 'jobs', else one per core)")
    r.add_argument("--threads", type=_count,
                   help="native threads per worker (default: the config's 'threads', else cores / jobs)")
    r.add_argument("--quiet", action="store_true", help="no progress bar and no summary table")
    r.add_argument("--fresh", action="store_true", help="ignore the finished cells stored in OUT/cells; run every cell")
    r.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on this Dask scheduler (implies executor dask)")
    r.set_defaults(func=cmd_run)

    sub.add_parser("attacks", help="list attacks, parameters and units").set_defaults(func=cmd_attacks)
    sub.add_parser("methods", help="list methods and parameters").set_defaults(func=cmd_methods)

    e = sub.add_parser("embed", help="watermark a mesh; writes the mesh and its record")
    e.add_argument("mesh", help="path or built-in name (pymeshlab:bunny)")
    e.add_argument("--method", required=True)
    e.add_argument("--key", type=int, required=True)
    e.add_argument("--out", required=True)
    e.add_argument("--record", help="record path (default: OUT with .json)")
    e.add_argument("--param", action="append", metavar="K=V")
    e.set_defaults(func=cmd_embed)

    x = sub.add_parser("extract", help="extract from a tested mesh; prints one JSON object")
    x.add_argument("tested")
    x.add_argument("--record", required=True)
    x.add_argument("--original", help="original mesh (non-blind methods)")
    x.set_defaults(func=cmd_extract)

    a = sub.add_parser("attack", help="apply one attack to a mesh")
    a.add_argument("mesh")
    a.add_argument("name")
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--out", required=True)
    a.add_argument("--param", action="append", metavar="K=V")
    a.set_defaults(func=cmd_attack)

    d = sub.add_parser("distortion", help="MRMS / Hausdorff (/ MSDM2) of OTHER against ORIGINAL; one JSON object")
    d.add_argument("original")
    d.add_argument("other")
    d.add_argument("--msdm2", action="store_true", help="also compute MSDM2 (slower)")
    d.add_argument("--local-ply", metavar="PLY",
                   help="write OTHER with its per-vertex MSDM2 (OTHER projected on ORIGINAL) as a coloured PLY")
    d.set_defaults(func=cmd_distortion)

    pl = sub.add_parser("plot", help="tables and plots of a results CSV")
    pl.add_argument("results")
    pl.add_argument("--out")
    pl.set_defaults(func=cmd_plot)

    cp = sub.add_parser("compare", help="compare a results CSV with a baseline cell by cell (rho, BER); "
                                        "exit 1 when a cell changed, went missing or errored")
    cp.add_argument("baseline", metavar="BASELINE.csv")
    cp.add_argument("new", metavar="NEW.csv")
    cp.add_argument("--rho-tol", type=float, default=0.02, help="largest |rho change| that still matches (0.02)")
    cp.add_argument("--ber-tol", type=float, default=0.02, help="largest |BER change| that still matches (0.02)")
    cp.add_argument("--max-rows", type=int, default=200, help="differences listed at most (200)")
    cp.set_defaults(func=cmd_compare)

    rp = sub.add_parser("report", help="baseline, robustness (Wang 2010 layout) and detection-statistics tables and plots of a run")
    rp.add_argument("dir", metavar="DIR", help="output folder of `meshmark run` (holding results.csv), or the CSV")
    rp.add_argument("--out", help="report folder (default: DIR/report)")
    rp.add_argument("--no-plots", action="store_true", help="tables only")
    rp.set_defaults(func=cmd_report)

    pp = sub.add_parser("paper", help="regenerate the seed paper's Figures 2-5 and Table 1 (or the lever ablation)")
    pp.add_argument("--config", help="sweep config (default: configs/paper.yaml; --ablation: configs/paper-beat.yaml)")
    pp.add_argument("--out", help="output folder (default: results/paper-figures; --ablation: results/ablation)")
    pp.add_argument("--quick", action="store_true", help="reduced mode on the embedded bunny (seconds; for tests)")
    pp.add_argument("--ablation", action="store_true", help="run the lever ablation of docs/ablation.md instead")
    pp.add_argument("--jobs", type=_count, help="worker processes of the sweep (default: the config's 'jobs')")
    pp.add_argument("--quiet", action="store_true", help="no progress output")
    pp.set_defaults(func=cmd_paper)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except MeshmarkError as exc:
        print(f"meshmark: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a write that failed (disk full, read-only): files already written stay intact
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"meshmark: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("meshmark: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
