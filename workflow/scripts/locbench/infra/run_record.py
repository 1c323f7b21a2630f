"""Which configuration a run folder belongs to, so that runs never overwrite each other silently.

A run's tables, figures and galleries land in ``results/runs/<run>/``. A configuration that
does not name its run (no ``run`` key) gets a name from its config files: ``default`` with
none beyond the embedded default, else the stems of the extra files joined with ``+``
(``--configfile my.yaml`` -> ``my``). The name depends on the file names only, never on what
they hold nor on where Snakemake runs, so that job processes, which read the Snakefile again
with the same ``--configfiles`` (locally or on cluster nodes, maybe by relative paths), find
the same folder.

The folder's ``run.json`` (:data:`RECORD`) records the config files that made it. A run whose
config files differ from the recorded ones (``run: default`` set in another file, ``--config
run=x`` naming another configuration's folder, two files ``a/my.yaml`` and ``b/my.yaml``) is
refused before any job runs: its tables would replace the other run's. Changing what the same
files hold is the ordinary incremental rebuild and is not refused; the record's hash of the
resolved configuration follows such edits, for provenance only.

Plain Python: the Snakefile passes in what Snakemake knows (the config files, the ``--config``
overrides) and turns :class:`RunFolderTaken` into its own error.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

from .io_utils import atomic_write_text

RECORD = "run.json"
DEFAULT_RUN = "default"
# config/schema.yaml, properties.run.pattern: the name is a path component and a wildcard value.
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
_NOT_ALLOWED = re.compile(r"[^A-Za-z0-9_.+-]+")


class RunFolderTaken(Exception):
    """The run folder records other config files than this run's."""


# -- the run's name ----------------------------------------------------------------------------

def _same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    return os.path.normpath(os.path.abspath(a)) == os.path.normpath(os.path.abspath(b))


def applied_configfiles(configfiles, default: str | os.PathLike) -> list[str]:
    """The config files in the order their values apply: the embedded default first (where it
    was loaded), then each ``--configfile`` as given.

    ``configfiles`` is Snakemake's ``workflow.configfiles``: the ``--configfile`` files first,
    the Snakefile's ``configfile:`` appended after them although it applies first. The default
    named again with ``--configfile`` changes nothing and is listed once.
    """
    given = [os.fspath(path) for path in configfiles]
    extra = extra_configfiles(given, default)
    return ([os.fspath(default)] if len(extra) < len(given) else []) + extra


def extra_configfiles(configfiles, default: str | os.PathLike) -> list[str]:
    """The config files beyond the embedded default, in the order they apply."""
    return [os.fspath(path) for path in configfiles if not _same_file(path, default)]


def sanitise(stem: str) -> str:
    """``stem`` as a run name (the schema's pattern): every run of other characters becomes
    ``_``, leading punctuation and a trailing ``_`` are dropped; "" when nothing is left."""
    return _NOT_ALLOWED.sub("_", stem).lstrip("_.+-").rstrip("_")


def derived_name(configfiles, default: str | os.PathLike) -> str:
    """The run name of a configuration without a ``run`` key (see the module's docstring).

    Raises ValueError, naming the file, where a file name has nothing usable in a name."""
    parts = []
    for path in extra_configfiles(configfiles, default):
        part = sanitise(Path(path).stem)
        if not part:
            raise ValueError(f"{path}: no run name can be made from this file name; set "
                             f"`run: <name>` in it (letters, digits and _ . + -)")
        parts.append(part)
    return "+".join(parts) if parts else DEFAULT_RUN


# -- the record --------------------------------------------------------------------------------

def shown_path(path: str | os.PathLike, workdir: str | os.PathLike) -> str:
    """``path`` relative to the working folder where it lies inside it, else absolute: the
    record then stays true when the working folder is moved or reached by another path."""
    path = os.path.normpath(os.path.abspath(path))
    # Also through symbolic links of the folders (/tmp -> /private/tmp), not of the file.
    candidates = [(path, os.path.normpath(os.path.abspath(workdir))),
                  (os.path.join(os.path.realpath(os.path.dirname(path)), os.path.basename(path)),
                   os.path.realpath(workdir))]
    for file, folder in candidates:
        if os.path.commonpath([file, folder]) == folder:
            return os.path.relpath(file, folder)
    return path


def config_digest(config: dict) -> str:
    """SHA-256 of the resolved configuration (keys sorted, so the same values give the same
    digest whatever the order of the files' keys)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def make_record(run: str, named: bool, configfiles, default: str | os.PathLike,
                overrides: dict, config: dict, workdir: str | os.PathLike = ".") -> dict:
    """What ``run.json`` holds for this run.

    ``named``: whether the configuration has a ``run`` key (else the name was derived);
    ``overrides``: the ``--config`` values (Snakemake's ``config_settings.config``)."""
    return {
        "run": run,
        "name": "set by the `run` key" if named else "derived from the config files",
        "configfiles": [shown_path(p, workdir) for p in applied_configfiles(configfiles, default)],
        "config_overrides": json.loads(json.dumps(dict(overrides), default=str)),
        "config_sha256": config_digest(config),
    }


def read_record(run_dir: str | os.PathLike) -> dict | None:
    """The folder's record; None where there is none (a new folder, or one made before runs
    were recorded). Raises RunFolderTaken for a record that cannot be read: guessing would
    risk the folder's tables."""
    path = Path(run_dir) / RECORD
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as error:
        raise RunFolderTaken(f"{path}: cannot be read ({error}); it records which config files "
                             f"made {Path(run_dir)}/. Repair or delete it.") from None
    if not isinstance(record, dict) or not isinstance(record.get("configfiles"), list):
        raise RunFolderTaken(f"{path}: not a run record (no list `configfiles`); it records "
                             f"which config files made {Path(run_dir)}/. Repair or delete it.")
    return record


def refusal(run_dir: Path, recorded: list, record: dict, set_in: str | None = None,
            suggestion: str | None = None) -> str:
    """The message of a refused run: the folder, both lists of config files, the key to set."""
    def listed(files):
        return " ".join(files) if files else "(none)"

    name = suggestion or "<name>"
    own = [f for f in record["configfiles"] if f not in recorded]
    if set_in == "--config":
        fix = f"pass another name: --config run={name}"
    elif set_in is not None or own:
        # The file to edit: the one that sets `run`, else this run's last own file (its
        # values win over the others').
        fix = f"set `run: {name}` in {set_in or own[-1]} or pass --config run={name}"
    else:  # the plain default run: it has no config file of its own to edit
        fix = f"pass --config run={name}"
    how = ("derived from the config files" if set_in is None else
           "set with --config" if set_in == "--config" else f"set in {set_in}")
    return "\n".join([
        f"The run folder {run_dir}/ belongs to another configuration: this run's tables, "
        "figures and gallery would replace that run's. This run stopped before running any "
        "job; the folder is as it was.",
        f"  recorded in {run_dir / RECORD}: config files {listed(recorded)}",
        f"  this run (run `{record['run']}`, {how}): config files "
        f"{listed(record['configfiles'])}",
        f"To give this run a folder of its own, {fix}. To replace that run's results with "
        f"this configuration's instead, delete {run_dir}/ first.",
    ])


def write(run_dir: str | os.PathLike, record: dict) -> bool:
    """Write ``record`` to the folder's run.json (atomically) unless it holds it already;
    whether it wrote. Only for a run that builds files, after :func:`claim`'s check."""
    path = Path(run_dir) / RECORD
    try:
        if json.loads(path.read_text()) == record:
            return False  # a rerun of the same configuration leaves the file untouched
    except (OSError, ValueError):
        pass
    atomic_write_text(path, json.dumps(record, indent=2) + "\n")
    return True


def where_run_is_set(configfiles, default: str | os.PathLike, overrides: dict) -> str | None:
    """Where ``run`` comes from: "--config", else the last config file that sets it (its
    value wins), else None. Only for the message of a refused run."""
    if "run" in overrides:
        return "--config"
    import yaml

    found = None
    for path in applied_configfiles(configfiles, default):
        try:
            with open(path, encoding="utf-8") as f:
                content = yaml.safe_load(f)
        except (OSError, ValueError, yaml.YAMLError):
            continue
        if isinstance(content, dict) and "run" in content:
            found = path
    return found


def claim(results: str | os.PathLike, config: dict, named: bool, configfiles,
          default: str | os.PathLike, overrides: dict, write_record: bool,
          workdir: str | os.PathLike = ".") -> Path:
    """Check that ``<results>/runs/<run>/`` is new or this configuration's and, if
    ``write_record``, record this configuration there; return the folder. The Snakefile calls
    it when a run starts (``write_record`` false for a dry run).

    ``config``: the resolved configuration, its ``run`` set; ``named``: whether it had a
    ``run`` key before the name was derived; ``configfiles``: ``workflow.configfiles``;
    ``overrides``: the ``--config`` values. Raises RunFolderTaken where the folder records
    other config files, or other files in another order (the order decides which file's
    values win); what the files hold may differ (an edited config: the incremental rebuild).
    """
    runs = Path(results) / "runs"
    folder = runs / config["run"]
    record = make_record(config["run"], named, configfiles, default, overrides, config, workdir)
    recorded = read_record(folder)
    if recorded is not None and recorded["configfiles"] != record["configfiles"]:
        set_in = where_run_is_set(configfiles, default, overrides) if named else None
        if set_in not in (None, "--config"):
            set_in = shown_path(set_in, workdir)
        raise RunFolderTaken(refusal(folder, recorded["configfiles"], record, set_in,
                                     _free_name(runs, record, named, configfiles, default)))
    if write_record:
        write(folder, record)
    return folder


def _free_name(runs: Path, record: dict, named: bool, configfiles, default) -> str | None:
    """A name to propose to a refused run that set `run`: the one it would get without it,
    where that folder is new or this configuration's."""
    if not named:
        return None  # its derived name is the refused one
    try:
        name = derived_name(configfiles, default)
        recorded = read_record(runs / name)
    except (ValueError, RunFolderTaken):
        return None
    if name == record["run"] or (recorded is not None
                                 and recorded["configfiles"] != record["configfiles"]):
        return None
    return name
