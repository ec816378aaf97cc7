"""The ``meshmark`` command line. User errors exit 2 with one line on stderr and no traceback."""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from watermark.errors import ConfigError, MeshmarkError


def _err(line: str) -> None:
    print(line, file=sys.stderr)


def cmd_run(args) -> int:
    from .api import run

    res = run(args.config, out=args.out, jobs=args.jobs, progress=not args.quiet, fresh=args.fresh,
              scheduler=args.scheduler, threads=args.threads, log=_err)
    out, rows, stats = res.out, res.rows, res.stats
    if stats.get("reused_cells"):
        _err(f"{stats['reused_cells']} cell(s) already in {out / 'cells'} (--fresh runs them again); "
             f"ran {stats['run_cells']} cell(s) in {stats['embeddings']} embedding(s)")
    n_err = res.n_errors
    if res.unchanged:
        _err(f"{out / 'results.csv'}: {len(rows)} rows, {n_err} errors; unchanged, and so is its report")
    else:
        _err(f"wrote {out / 'results.csv'}: {len(rows)} rows, {n_err} errors, {res.elapsed_s:.1f} s")
    if not args.quiet:
        _print_summary(out / "results.csv")
    if n_err:
        first = next(r for r in rows if r.get("status") != "ok")
        _err(f"{n_err} cell(s) failed; first: {first.get('attack')} {first.get('level')}: {first.get('error')}")
        return 1
    return 0


def _tables_and_plots(csv_path: Path, out: Path, plots: bool = True) -> list[Path]:
    """The full report (``bench.report.run_report``) of a results CSV, written into ``out``."""
    from .report.run_report import write_report

    return write_report(csv_path, out, plots=plots)


def _print_summary(csv_path: Path) -> None:
    import pandas as pd

    from .report.run_report import prepare, robustness
    from .sweep.results import read_results
    from .report.stats import h1_rows

    t, _ = robustness(prepare(h1_rows(read_results(csv_path))), score="rho")
    if t.empty:
        return
    with pd.option_context("display.max_rows", 500, "display.width", 200, "display.max_colwidth", 60):
        print(t.to_string(index=False, float_format=lambda x: f"{x:.3f}"))


def cmd_compare(args) -> int:
    from .report.compare import compare_files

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
    from .report.run_report import write_report

    src = Path(args.dir)
    csv_path = src if src.is_file() else src / "results.csv"
    if not csv_path.is_file():
        raise MeshmarkError(f"{src}: no results.csv here (write one with `meshmark run CONFIG --out {src}`)")
    out = Path(args.out) if args.out else csv_path.parent / "report"
    for p in write_report(csv_path, out, plots=not args.no_plots):
        print(p)
    if args.html:  # the leaderboard page of this one run (bench.report.leaderboard)
        from .report.leaderboard import write_leaderboard

        for p in write_leaderboard([csv_path.parent], out, formats=("html",)):
            print(p)
    return 0


def cmd_leaderboard(args) -> int:
    """One ranking of every method setting of the run folders, per calibration target (bench.report.leaderboard)."""
    from .report.leaderboard import write_leaderboard

    for p in write_leaderboard(args.dirs, args.out, render=not args.no_render, pooled=args.pool):
        print(p)
    return 0


def cmd_check(args) -> int:
    """A method's conformance verdict (bench.conformance): exit 1 when a check fails."""
    from watermark.params import parse_cli_params

    from .conformance import check_method

    verdict = check_method(args.method, parse_cli_params(args.param), models=args.model, plugins=args.plugin or (),
                           calibrate_param=args.calibrate_param, selfcheck=args.selfcheck)
    print(json.dumps(verdict.to_dict(), indent=1) if args.json else verdict.table())
    return 0 if verdict.ok else 1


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
        knows = "; the attacker knows the method" if a.knows == "method" else ""
        print(f"{a.name}  (family {a.family}{', random' if a.random else ''}{knows}; "
              f"{a.origin or 'unknown origin'}): {first}")
        print("\n".join(_describe(a.params)))
    return 0


def cmd_methods(args) -> int:
    from watermark.base import list_methods

    for m, origin in list_methods():
        blind = "blind: a parameter" if any(p.name == "blind" for p in m.params) else ("blind" if m.blind else "non-blind")
        print(f"{m.name}  ({blind}; {origin}): {m.summary}")
        print("\n".join(_describe(m.params)))
    return 0


def cmd_embed(args) -> int:
    from watermark.base import check_record, get_method
    from watermark.mesh import load_mesh, load_mesh_as_given, save_mesh
    from watermark.params import parse_cli_params

    from .sweep.results import read_record, write_record

    mesh = load_mesh(args.mesh)
    method = get_method(args.method)
    wm, record = method.embed(mesh, args.key, **parse_cli_params(args.param))
    check_record(record, method.name)
    out = Path(args.out)
    rec_path = Path(args.record) if args.record else out.with_suffix(".json")
    if rec_path.resolve() == out.resolve():
        raise MeshmarkError(f"{out}: the record and the mesh would be the same file")
    # written beside their destinations first, moved into place only once they read back: a failed
    # check (or a crash) leaves files already at --out / --record as they were
    tmp_out = out.with_name(f".{out.stem}.meshmark-tmp{out.suffix}")
    tmp_rec = rec_path.with_name(f".{rec_path.stem}.meshmark-tmp{rec_path.suffix}")
    try:
        save_mesh(wm, tmp_out)
        write_record(tmp_rec, record)
        if args.selfcheck != "off":  # issue 16: read both files back; a mark that does not read back is no mark
            from watermark.selfcheck import check_embedding

            check_embedding(method, mesh, load_mesh_as_given(tmp_out), read_record(tmp_rec),  # as extract reads it
                            criterion=args.selfcheck)
        os.replace(tmp_out, out)
        os.replace(tmp_rec, rec_path)
    finally:
        tmp_out.unlink(missing_ok=True)
        tmp_rec.unlink(missing_ok=True)
    print(json.dumps({"mesh": str(out), "record": str(rec_path), "method": method.name,
                      "n_vertices": wm.n_vertices}))
    return 0


def cmd_extract(args) -> int:
    from watermark.base import get_method
    from watermark.mesh import load_mesh, load_mesh_as_given

    from .sweep.results import read_record

    record = read_record(args.record)
    method = get_method(record["method"])
    tested = load_mesh_as_given(args.tested)  # the tested file exactly as an attack or a tool left it
    original = load_mesh(args.original) if args.original else None
    res = method.extract(tested, record, original)
    answer = res.to_dict()
    if args.bits and res.bits is not None:  # the extracted payload (it is the secret when the mark is intact:
        answer["bits"] = "".join(str(int(b)) for b in res.bits)  # only on request), as a detections CSV takes it
    print(json.dumps(answer))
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
    from watermark.mesh import load_mesh_as_given

    from .metrics import measure

    # metrics measure the files as given (as Metro and MEPP2 read them): no repair
    a, b = load_mesh_as_given(args.original), load_mesh_as_given(args.other)
    values = measure(["mrms", "hausdorff"], a, b)
    if args.msdm2 or args.local_ply:
        from .metrics.msdm2 import msdm2

        res = msdm2(b.vertices, b.faces, a.vertices, a.faces)  # symmetric; local_x: OTHER on ORIGINAL
        values["msdm2"] = float(res["msdm2"])
        if args.local_ply:
            from .report.localmap import write_scalar_ply

            write_scalar_ply(b, res["local_x"], args.local_ply, name="msdm2")
            values["local_ply"] = str(args.local_ply)
    if args.msdm:
        from .metrics.msdm import msdm

        # MEPP v1's MSDM: ORIGINAL is its first mesh; a pair without correspondence is an error
        values["msdm"] = float(msdm(a.vertices, a.faces, b.vertices, b.faces)["msdm"])
    print(json.dumps(values))
    return 0


def cmd_attack_set(args) -> int:
    from .offline import parse_watermarked, write_attack_set

    rows = write_attack_set(args.config, parse_watermarked(args.watermarked), args.out, mesh_format=args.format,
                            progress=None if args.quiet else _err)
    n_err = sum(r["status"] != "ok" for r in rows)
    _err(f"wrote {Path(args.out) / 'index.csv'}: {len(rows)} attacked meshes, {n_err} errors")
    return 1 if n_err else 0


def cmd_score(args) -> int:
    from .offline import score

    rows = score(args.index, args.detections, args.out, payload=args.payload, threshold=args.threshold,
                 method_label=args.label, key=args.key, plots=not args.no_plots)
    n_err = sum(r["status"] != "ok" for r in rows)
    _err(f"wrote {Path(args.out) / 'results.csv'}: {len(rows)} rows, {n_err} errors")
    if n_err:
        first = next(r for r in rows if r["status"] != "ok")
        _err(f"{n_err} row(s) failed; first: {first['attack']} {first['level']}: {first['error']}")
        return 1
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

    plugin = argparse.ArgumentParser(add_help=False)
    plugin.add_argument("--plugin", action="append", metavar="MODULE|FILE.py",
                        help="import a plugin first (a module, or a .py file): its methods and attacks "
                             "become available; repeatable (docs/plugins.md)")
    sub.add_parser("attacks", parents=[plugin], help="list attacks, parameters and units").set_defaults(func=cmd_attacks)
    sub.add_parser("methods", parents=[plugin], help="list methods and parameters").set_defaults(func=cmd_methods)

    e = sub.add_parser("embed", parents=[plugin], help="watermark a mesh; writes the mesh and its record")
    e.add_argument("mesh", help="path or built-in name (pymeshlab:bunny)")
    e.add_argument("--method", required=True)
    e.add_argument("--key", type=int, required=True)
    e.add_argument("--out", required=True)
    e.add_argument("--record", help="record path (default: OUT with .json)")
    e.add_argument("--param", action="append", metavar="K=V")
    e.add_argument("--selfcheck", choices=("exact", "detect", "off"),
                   help="the self-check's criterion (extract from the written files): exact (rho = 1, BER 0), "
                        "detect (detected with p below the method's bound) or off; default: the method's")
    e.add_argument("--no-check", dest="selfcheck", action="store_const", const="off", help="--selfcheck off")
    e.set_defaults(func=cmd_embed)

    ck = sub.add_parser("check", parents=[plugin], help="a method's conformance verdict on the built-in meshes "
                                                        "(pass / warn / fail per check); exit 1 when one fails")
    ck.add_argument("method")
    ck.add_argument("--param", action="append", metavar="K=V", help="a method parameter; repeatable")
    ck.add_argument("--model", action="extend", nargs="+", metavar="MESH",
                    help="meshes (paths or built-in names; default pymeshlab:bunny cow bone airplane); the first "
                         "is the one every check embeds in")
    ck.add_argument("--calibrate-param", default="alpha", metavar="NAME",
                    help="the strength parameter a config calibrates (calibrate.param; alpha)")
    ck.add_argument("--selfcheck", choices=("exact", "detect", "off"),
                    help="the read-back criterion, as a config's selfcheck: sets it (default: the method's own)")
    ck.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    ck.set_defaults(func=cmd_check)

    x = sub.add_parser("extract", parents=[plugin], help="extract from a tested mesh; prints one JSON object")
    x.add_argument("tested")
    x.add_argument("--record", required=True)
    x.add_argument("--original", help="original mesh (non-blind methods)")
    x.add_argument("--bits", action="store_true",
                   help="also print the extracted bits as a 0/1 string (they reveal the payload; for "
                        "the offline protocol's detections)")
    x.set_defaults(func=cmd_extract)

    a = sub.add_parser("attack", parents=[plugin], help="apply one attack to a mesh")
    a.add_argument("mesh")
    a.add_argument("name")
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--out", required=True)
    a.add_argument("--param", action="append", metavar="K=V")
    a.set_defaults(func=cmd_attack)

    d = sub.add_parser("distortion", help="MRMS / Hausdorff (/ MSDM2, MSDM) of OTHER against ORIGINAL; one JSON object")
    d.add_argument("original")
    d.add_argument("other")
    d.add_argument("--msdm2", action="store_true", help="also compute MSDM2 (slower)")
    d.add_argument("--msdm", action="store_true",
                   help="also compute MSDM (Lavoue 2006, as MEPP v1 / the Wang 2010 benchmark; needs the same vertices)")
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

    rp = sub.add_parser("report", parents=[plugin], help="baseline, robustness (Wang 2010 layout) and detection-statistics tables and plots of a run")
    rp.add_argument("dir", metavar="DIR", help="output folder of `meshmark run` (holding results.csv), or the CSV")
    rp.add_argument("--out", help="report folder (default: DIR/report)")
    rp.add_argument("--no-plots", action="store_true", help="tables only")
    rp.add_argument("--html", action="store_true", help="also OUT/leaderboard.html, the leaderboard page of this run")
    rp.set_defaults(func=cmd_report)

    lb = sub.add_parser("leaderboard", parents=[plugin], help="rank every method setting of run folders per calibration target; "
                                            "writes leaderboard.html, .tex and .md")
    lb.add_argument("dirs", nargs="+", metavar="DIR", help="output folders of `meshmark run` (or their results.csv)")
    lb.add_argument("--out", required=True, help="folder for leaderboard.html, leaderboard.tex, leaderboard.md")
    lb.add_argument("--no-render", action="store_true", help="no renderings of the watermarked models (no re-embedding)")
    lb.add_argument("--pool", action="store_true", help="rank runs of different protocols (fingerprints) together; "
                                                        "the page says what differs")
    lb.set_defaults(func=cmd_leaderboard)

    ats = sub.add_parser("attack-set", help="offline protocol: write every attacked mesh of a config's attacks "
                                             "for watermarked meshes, with SET/index.csv")
    ats.add_argument("config")
    ats.add_argument("--watermarked", action="append", required=True, metavar="NAME=PATH",
                     help="a watermarked mesh for model NAME (as written under the config's models:); repeatable")
    ats.add_argument("--out", required=True, metavar="SET")
    ats.add_argument("--format", default="ply", choices=("ply", "off", "obj", "stl"),
                     help="file format of the attacked meshes (full precision; STL is float32)")
    ats.add_argument("--quiet", action="store_true")
    ats.set_defaults(func=cmd_attack_set)

    sc = sub.add_parser("score", help="offline protocol: score a detections CSV (id, bits or rho) against an "
                                      "attack set; writes results.csv and the report")
    sc.add_argument("index", metavar="SET/index.csv")
    sc.add_argument("detections", metavar="DETECTIONS.csv")
    sc.add_argument("--payload", metavar="BITS", help="the embedded bits as a 0/1 string (for detections with bits)")
    sc.add_argument("--out", required=True)
    sc.add_argument("--threshold", type=float, default=0.5, help="detected when rho > threshold (0.5)")
    sc.add_argument("--label", default="offline", help="the method setting's name in the tables (offline)")
    sc.add_argument("--key", type=int, help="the stego-key, recorded in the key column")
    sc.add_argument("--no-plots", action="store_true")
    sc.set_defaults(func=cmd_score)

    pp = sub.add_parser("paper", help="regenerate the seed paper's Figures 2-5 and Table 1 (or the lever ablation)")
    pp.add_argument("--config", help="sweep config (default: configs/paper.yaml; --ablation: configs/paper-beat.yaml)")
    pp.add_argument("--out", help="output folder (default: results/paper-figures; --ablation: results/ablation)")
    pp.add_argument("--quick", action="store_true", help="reduced mode on the embedded bunny (seconds; for tests)")
    pp.add_argument("--ablation", action="store_true", help="run the lever ablation of docs/ablation.md instead")
    pp.add_argument("--jobs", type=_count, help="worker processes of the sweep (default: the config's 'jobs')")
    pp.add_argument("--quiet", action="store_true", help="no progress output")
    pp.set_defaults(func=cmd_paper)
    return p


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    text = str(message)
    return (text if text.startswith("meshmark") else f"meshmark: warning: {text}") + "\n"


def _terminate(signum, frame):
    from .sweep.driver import Interrupted

    raise Interrupted(signum)


def main(argv=None) -> int:
    import signal
    import warnings

    from .sweep.driver import Interrupted

    warnings.formatwarning = _one_line_warning  # a warning is one line on stderr, like an error
    args = build_parser().parse_args(argv)
    import threading

    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None  # SIGTERM stops a run as Ctrl-C does
    try:
        if getattr(args, "plugin", None):
            from watermark.plugins import ensure_plugins, plugin_sources

            ensure_plugins(plugin_sources(args.plugin, Path.cwd(), where="--plugin"), where="--plugin")
        return args.func(args)
    except MeshmarkError as exc:
        print(f"meshmark: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a write that failed (disk full, read-only): files already written stay intact
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"meshmark: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: the workers are stopped, finished cells stored
        signum = exc.signum if isinstance(exc, Interrupted) else signal.SIGINT
        name = signal.Signals(signum).name
        out = getattr(exc, "out", None)
        if out is not None:
            print(f"meshmark: interrupted by {name}; the finished cells are stored in {out / 'cells'}: "
                  f"run the same command again to resume", file=sys.stderr)
        else:
            print(f"meshmark: interrupted by {name}", file=sys.stderr)
        return 128 + int(signum)
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
