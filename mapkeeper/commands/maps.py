"""`mapkeeper maps ...`: the map store (list, verify, install-first, restore, commit-remap, export, import, stamp,
report).

Every command takes ``--spec`` (default $MAPKEEPER_SPEC): the store is the spec's
``maps.directory``. Restore, commit-remap and import refuse while the navigation
unit is active (``systemctl is-active <services.navigation>``; $MAPKEEPER_SYSTEMCTL
names another program to ask) or while another writer holds the store lock.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mapkeeper.commands._common import add_json, add_spec_option, emit_json, spec_path

if TYPE_CHECKING:
    from mapkeeper.store import MapStore, Version

__all__ = ["register"]


def _store(args: argparse.Namespace) -> MapStore:
    """The spec's store (or --maps-dir's); StoreError (exit 2) naming the path when the folder is not there."""
    from mapkeeper.components.units import navigation_probe
    from mapkeeper.errors import StoreError
    from mapkeeper.schema import load_spec
    from mapkeeper.store import MapStore

    path = spec_path(args)
    assert path is not None
    loaded = load_spec(path).with_maps_dir(args.maps_dir)
    store = MapStore.from_spec(loaded, navigation_active=navigation_probe(loaded.spec.services.navigation))
    try:
        store.folder.require()
    except StoreError as exc:  # else a mistyped path lists as an empty history and verifies "ok"
        what = "path is a file, not a folder" if store.root.exists() else "folder does not exist"
        source = "--maps-dir" if args.maps_dir is not None else f"maps.directory of {path}"
        raise StoreError(f"no map store here: the {what} ({source})", path=exc.path) from None
    return store


def _os_errors_as_store_errors(verb: str, handler: Callable[[argparse.Namespace], int]) -> Any:
    """``handler``, with an OSError the store did not word itself (an unreadable folder, a mask file that
    cannot be written) turned into one line, exit 2 (issue 14.7). A closed stdout stays the CLI's."""

    def run(args: argparse.Namespace) -> int:
        from mapkeeper.errors import StoreError
        from mapkeeper.store._fs import os_error_message

        try:
            return handler(args)
        except BrokenPipeError:
            raise
        except OSError as exc:
            raise StoreError(f"maps {verb} failed: {os_error_message(exc)}") from exc

    return run


def _warnings(store: MapStore) -> None:
    """Print what the store noticed and repaired on the way (a lost pointer, a written-through kept file)."""
    from mapkeeper import printer

    for w in store.warnings:
        printer.warn(w)


def _mb(n: int) -> str:
    return f"{n / 1e6:.2f} MB"


def _growth(v: Version, older: Version | None, kept_name: str) -> str:
    if older is None:
        return ""
    d = v.graph_bytes(kept_name) - older.graph_bytes(kept_name)
    base = older.graph_bytes(kept_name)
    pct = f" ({100 * d / base:+.0f}%)" if base else ""
    return f"{d / 1e6:+.2f} MB{pct}"


def _keepout_status(store: MapStore) -> dict[str, Any] | None:
    """Whether navigation serves the keepout mask: only one stamped with the kept identity (nav.launch.py's
    keepout_check, mapkeeper/templates/launch/nav.launch.py.j2, applies the same rule at every start)."""
    mask = store.keepout_mask
    if not mask.exists():
        return None
    kept, made_for = store.identity(), store.identity_of(mask)
    return {"mask": str(mask), "served": kept is not None and made_for == kept, "made_for": made_for, "kept": kept}


def _list(args: argparse.Namespace) -> int:
    from mapkeeper import printer

    store = _store(args)
    versions = store.versions()
    problems = {v.stamp: store.verify_version(v) for v in versions}
    kept_problems = store.kept_problems()
    if args.json:
        docs = []
        for v in versions:
            d = v.to_json()
            d["kept"] = v.kept
            d["graph_bytes"] = v.graph_bytes(store.kept)
            d["problems"] = [p.format() for p in problems[v.stamp]]
            docs.append(d)
        emit_json(
            {
                "store": str(store.root),
                "kept": next((v.stamp for v in versions if v.kept), None),
                "legacy_files": [str(p) for p in store.legacy_files()],
                "keepout": _keepout_status(store),
                "kept_problems": [p.format() for p in kept_problems],
                "versions": docs,
            }
        )
        return 0
    rows = []
    for i, v in enumerate(versions):
        older = versions[i + 1] if i + 1 < len(versions) else None
        graph = v.graph_bytes(store.kept)
        image = sum(e.size for n, e in v.files.items() if n.startswith(f"{store.live}."))
        ok = (
            "ok"
            if not problems[v.stamp]
            else "; ".join(f"{p.kind} {p.where.rsplit('/', 1)[-1]}" for p in problems[v.stamp])
        )
        rows.append(
            [
                ("* " if v.kept else "  ") + v.stamp,
                v.why,
                _mb(graph),
                _mb(image),
                _growth(v, older, store.kept),
                v.identity,
                ok,
            ]
        )
    printer.table(
        f"map store {store.root} (* = kept)",
        ["stamp", "why", "graph", "image", "growth", "identity", "verified"],
        rows,
        keep=["stamp"],  # `maps restore STAMP` needs it whole
    )
    for p in store.legacy_files():
        printer.warn(f"{p} is not managed by the store yet; the next save or install adopts it")
    for problem in kept_problems:
        printer.warn(f"the kept map is not whole: {problem.format()}")
    keepout = _keepout_status(store)
    if keepout is not None and not keepout["served"]:
        made_for = keepout["made_for"] or "(no identity: no readable .mapid sidecar)"
        printer.warn(
            f"{keepout['mask']} was made for map {made_for}, not the kept map {keepout['kept']}: navigation starts "
            "without it (a mask in another map's frame forbids the wrong places); make a new one, or "
            "`mapkeeper maps stamp` it if it was made on the kept map"
        )
    if not versions:
        printer.line("no versions yet: install the first map with `mapkeeper maps install-first NAME`")
    return 0


def _verify(args: argparse.Namespace) -> int:
    from mapkeeper import printer

    store = _store(args)
    problems = store.verify()
    versions = store.versions()
    if args.json:
        emit_json(
            {
                "store": str(store.root),
                "versions": len(versions),
                "ok": not problems,
                "problems": [{"where": p.where, "kind": p.kind, "detail": p.detail} for p in problems],
            }
        )
    else:
        for p in problems:
            printer.line(p.format())
        state = "ok" if not problems else f"{len(problems)} problem(s)"
        printer.line(f"{store.root}: {len(versions)} version(s) checked against their manifests: {state}")
    return 1 if problems else 0


def _install_first(args: argparse.Namespace) -> int:
    import datetime

    from mapkeeper import printer

    store = _store(args)
    name = args.name or store.original
    installed = store.install_first(name)
    _warnings(store)
    if not installed:
        p = store.kept_paths[0]
        try:
            st = p.stat()
            when = datetime.datetime.fromtimestamp(st.st_mtime).strftime("%b %d %H:%M")
            printer.line(f"kept graph exists: {p} ({st.st_size} bytes, {when}); nothing copied")
        except OSError:
            printer.line(f"kept graph exists: {p} (link into the store); nothing copied")
        return 0
    v = store.kept_version()
    assert v is not None
    for n in store.graph_names:
        printer.line(f"'{store.root / name}{Path(n).suffix}' -> '{store.root / n}'")
    live = sorted(n for n in v.files if n not in store.graph_names)
    if live:
        printer.line(f"'{store.root / name}.yaml' -> live image {', '.join(live)}")
    printer.line(f"kept graph installed from {name} (version {v.stamp}, identity {v.identity})")
    return 0


def _restore(args: argparse.Namespace) -> int:
    from mapkeeper import printer

    store = _store(args)
    r = store.restore(args.stamp)
    _warnings(store)
    if args.json:
        emit_json(
            {
                "kept": r.version.stamp,
                "restored_from": r.source.stamp,
                "identity": r.version.identity,
                "identity_changed": r.identity_changed,
                "removed": r.removed,
                "rewritten": r.rewritten,
                "checksums": [{"file": n, "kept": a, "manifest": b, "equal": a == b} for n, a, b in r.checksums],
            }
        )
    else:
        name_w = max([24, *(len(n) + 1 for n, _, _ in r.checksums)])
        stamp_w = max(12, len(r.source.stamp))
        printer.line(f"sha256 (first 12 hex digits) of the kept files now and in the manifest of {r.source.stamp}:")
        printer.line(f"{'file':<{name_w}}{'kept now':<14}{r.source.stamp:<{stamp_w + 2}}check")
        for n, a, b in r.checksums:
            printer.line(f"{n:<{name_w}}{a[:12]:<14}{b[:12]:<{stamp_w + 2}}{'equal' if a == b else 'DIFFERENT'}")
        for n in r.removed:
            printer.line(f"removed stale {store.root / n} (not part of {r.source.stamp})")
        for note in r.rewritten:
            printer.line(f"fixed the live image of {r.source.stamp}: {note}")
        printer.line(
            f"restored {r.source.stamp} as the kept map (new version {r.version.stamp}); start navigation again"
        )
        if r.identity_changed:
            printer.warn(f"the kept map identity is now {r.version.identity}: check the keepout mask and home pose")
    return 0 if all(a == b for _, a, b in r.checksums) else 1


def _commit_remap(args: argparse.Namespace) -> int:
    from mapkeeper import printer

    store = _store(args)
    r = store.commit_remap(args.dir)
    _warnings(store)
    if args.json:
        emit_json(
            {
                "kept": r.version.stamp,
                "identity": r.version.identity,
                "previous": r.previous.stamp if r.previous else None,
                "stale": [str(p) for p in r.stale],
            }
        )
    else:
        printer.line(
            f"the remap from {args.dir} is the kept map now: version {r.version.stamp}, identity "
            f"{r.version.identity}" + (f"; the old one ({r.previous.stamp}) stays in history" if r.previous else "")
        )
    old = r.previous.identity if r.previous else "the old map"
    for p in r.stale:
        printer.warn(
            f"{p} was made for {old}; it no longer fits the new map's frame (make a new keepout mask, set home again)"
        )
    if r.previous and not r.stale:
        printer.warn(f"a keepout mask or home pose made for {old} no longer fits the new map's frame")
    return 0


def _export(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.store import export_store

    r = export_store(_store(args), args.output)
    if args.json:
        emit_json({"bundle": str(r.path), "kept": r.kept, "versions": r.versions, "extras": r.extras, "bytes": r.size})
    else:
        printer.line(
            f"{r.path}: {len(r.versions)} version(s) (kept {r.kept}), {len(r.extras)} other file(s), {_mb(r.size)}"
        )
    return 0


def _import(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.store import import_bundle

    store = _store(args)
    r = import_bundle(store, args.bundle, replace=args.replace)
    _warnings(store)
    if args.json:
        emit_json(
            {
                "kept": r.kept.stamp,
                "identity": r.kept.identity,
                "added": r.added,
                "skipped": r.skipped,
                "extras": r.extras,
            }
        )
    else:
        printer.line(
            f"{args.bundle}: checksums ok; added {len(r.added)} version(s), {len(r.skipped)} already "
            f"present; kept map {r.kept.stamp} ({r.kept.identity})"
        )
    return 0


def _stamp(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.errors import CheckFailed
    from mapkeeper.store import IdentityMismatch

    store = _store(args)
    bad = 0
    for f in args.files:
        if args.check:
            try:
                ident = store.check_identity(f)
                printer.line(f"{f}: made for the kept map {ident}")
            except IdentityMismatch as exc:
                printer.error(str(exc))
                bad += 1
        else:
            printer.line(f"{f}: stamped as made for {store.stamp_identity(f)}")
    if bad:
        raise CheckFailed(f"{bad} file(s) were not made for the kept map")
    return 0


def _report(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.errors import UsageError
    from mapkeeper.fsutil import atomic_write_text, check_output_path, make_parent_folders
    from mapkeeper.report.build import from_bundle, from_store
    from mapkeeper.schema import load_spec
    from mapkeeper.store import MapStore

    if args.output is None and not args.json:
        raise UsageError("maps report: give -o FILE.html (the page) and/or --json (the data)")
    if args.from_bundle is not None and args.maps_dir is not None:
        raise UsageError("maps report: --from-bundle reads a bundle, --maps-dir a folder: give one of them")
    if args.output is not None:
        check_output_path(args.output, make_parents=True)  # before the slow work
    path = spec_path(args)
    assert path is not None
    loaded = load_spec(path)
    robot, page = loaded.spec.robot.name, args.output is not None
    if args.from_bundle is not None:
        like = MapStore.from_spec(loaded, navigation_active=None)
        made = from_bundle(args.from_bundle, like, robot=robot, page=page)
    else:
        made = from_store(_store(args), robot=robot, page=page)
    if args.output is not None and made.html is not None:
        make_parent_folders(args.output)
        atomic_write_text(args.output, made.html)
    r = made.report
    if args.json:
        emit_json(r.to_json())
    else:
        printer.line(
            f"wrote {args.output} ({_mb(len(made.html or ''))}): {len(r.versions)} version(s), "
            f"{len(r.quarantine)} refused save(s), store {'ok' if r.state.verify_ok else 'NOT ok'}"
        )
    for piece in r.stale:
        printer.warn(f"{piece.name} was made for {piece.identity or 'no recorded map'}, not for the kept map")
    return 0


def register(sub: argparse._SubParsersAction[Any]) -> None:
    """Register `maps list|verify|install-first|restore|commit-remap|export|import|stamp|report`."""
    group = sub.add_parser("maps", help="the map store: kept graph, history, restore, backup")
    verbs = group.add_subparsers(dest="verb", metavar="VERB")

    def verb(name: str, help_: str, handler: Any, *, json_: bool = True) -> argparse.ArgumentParser:
        p: argparse.ArgumentParser = verbs.add_parser(name, help=help_, description=help_)
        add_spec_option(p)
        p.add_argument("--maps-dir", type=Path, help="the store's folder (default: maps.directory of the spec)")
        if json_:
            add_json(p)
        p.set_defaults(handler=_os_errors_as_store_errors(name, handler))
        return p

    verb("list", "the history as a table: stamp, why, sizes, growth, identity, verified", _list)
    verb("verify", "check every version against its manifest (exit 1 when anything is wrong)", _verify)
    p = verb(
        "install-first",
        "make a first map the kept graph, once; never overwrites a kept graph",
        _install_first,
        json_=False,
    )
    p.add_argument("name", nargs="?", help="base name of the first map in the maps folder (default: maps.original)")
    p = verb("restore", "make a version from history the kept map again (navigation must be stopped)", _restore)
    p.add_argument("stamp", help="the version's stamp (see `maps list`)")
    p = verb(
        "commit-remap", "make a fresh mapping (graph pair + image) the kept map with a new identity", _commit_remap
    )
    p.add_argument("dir", type=Path, help="folder with one NAME.posegraph + NAME.data and NAME.yaml + image")
    p = verb("export", "write a backup bundle (one tar with every version and its manifests)", _export)
    p.add_argument("-o", "--output", type=Path, required=True, help="bundle file to write (FILE.tar)")
    p = verb("import", "check a backup bundle completely, then restore it into the store", _import)
    p.add_argument("bundle", type=Path, help="a bundle written by `maps export`")
    p.add_argument(
        "--replace",
        action="store_true",
        help="the store already keeps a map: make the bundle's kept version the kept one",
    )
    p = verb("stamp", "mark a keepout mask / home pose as made for the kept map (or --check it)", _stamp, json_=False)
    p.add_argument("files", type=Path, nargs="+", help="keepout mask YAML, home pose JSON, ...")
    p.add_argument("--check", action="store_true", help="only check; exit 1 when a file was made for another map")
    p = verb("report", "the map history as one self-contained HTML page (pictures, plot, quarantine)", _report)
    p.add_argument("-o", "--output", type=Path, help="the page to write (FILE.html)")
    p.add_argument(
        "--from-bundle",
        type=Path,
        metavar="FILE.tar",
        help="read a backup bundle (checked as `maps import` checks it) instead of the maps folder; nothing restored",
    )
