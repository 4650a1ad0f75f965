"""Run files: a header saying what was measured and where, then flat records; resumable.

`DIR/run.json` is the one thing tables read (`mpbench.report`), never the models or the data:

```
{"schema": 2,
 "header": {mpbench version, created, command, git sha and dirty flag, python, platform, CPU,
            cores, threads (torch / BLAS settings where known), package versions,
            data spec, split, content hash of the evaluated data, map spec, metric settings,
            scenes evaluated and excluded, notes},
 "sessions": [{started, command, git sha, dirty}, ...],   # one per `mpbench run` into DIR
 "models": {name: {family, input_kind, modes, needs_map, qualname, predictions?}},
 "records": {"fields": [model, metric, value, k, n, kind, split, min_criterion, session,
                        n_agents, runtime, threads, batch, counter, n_polylines, n_scored,
                        device, source, scene_id, group, std, n_seeds],
             "rows": [[one record's values in that order, trailing nulls left off], ...]},
 "details": {kind: {model: {...}}},   # structured results behind the records (op lists, parity)
 "errors": [{model, scene_id, message}, ...]}
```

A record is one number: `value` of `metric` for `model` at `k` modes on `n` scenes of `split`
(`value` is null in the file where the metric is undefined, NaN in Python; `k` is null for
metrics that have none, such as the timings `fit_s` and `predict_s`). `min_criterion` names how
the best of k > 1 modes was chosen ("fde" is the official Argoverse rule) on the metrics where
that applies. `kind` names the suite: "accuracy" (scenes through a model), "complexity"
(parameters and MAC counts of one scene of `n_agents` agents, by `counter`) or "latency" (timings
of one call on `runtime` with `threads` threads and `batch` scenes, in a scene of `n_agents`
agents and, for models that read a map, `n_polylines` map polylines; `device` where not the
CPU), "complexity-scored" and "latency-scored" (a joint task's: the same of predicting
`n_scored` scored agents of the scene, `mpbench.run.cost.scored`) or "latency-data" (the same
timings over a dataset's own scenes, one record per `scene_id` of `source`, and their
percentiles) or "breakdown" (accuracy over the scenes of one `group`:
a trajectory class of the focal agent, "class=left", or an agent-count bucket,
"agents=11-30"; `mpbench.eval.breakdown`). The cost, scene and group fields are unset on
accuracy records (null in their rows). Schema 1 wrote each record as a dict of its fields;
`mpbench.run.record_rows` reads both (`record_dicts`). `details` keeps what is not one
number: which ops a counter had no rule for, ONNX parity, the machine's GEMM peak.

The whole file is rewritten atomically (`mpbench.core.atomic`) after each model, so a run killed
midway keeps every model that finished; re-running into the same DIR skips models already recorded.
One process writes a DIR at a time: `RunFile.open` locks it (`mpbench.core.locks`), and a second
writer is refused with one line naming the first, whose models it would otherwise drop.
A DIR holds one run: opening it with a header for another task (its K values, `--k`, included:
a record at K=3 is another than one at K=6, and a model recorded at other Ks would be skipped
with its missing Ks unmeasured), other scenes (by content hash, however their path is spelled),
split, map or metric settings is refused rather than mixing
numbers that do not compare, and fitting on other scenes than an earlier session did is refused
when they are loaded (`train_content_hash`, `mpbench.run.context`). Each record names the
session (the `mpbench` invocation) that wrote it, so a table whose rows come from several
invocations can show each row's own command and git sha.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields, replace
from datetime import UTC, datetime
from pathlib import Path

from mpbench import __version__
from mpbench.core.atomic import atomic_write_text
from mpbench.core.env import thread_settings
from mpbench.core.errors import MpbenchError
from mpbench.core.locks import Lock, lock_run_folder
from mpbench.run.record_rows import dumps_rows, record_dicts, to_rows

SCHEMA_VERSION = 2
#: The schemas this mpbench reads: 1 (records as dicts), 2 (records as rows, `record_rows`).
READS = (1, 2)
RUN_FILE = "run.json"
KINDS = (
    "accuracy", "breakdown", "complexity", "latency", "latency-data", "complexity-scored",
    "latency-scored",
)  # fmt: skip
#: Record fields of the cost suites, written only where set.
COST_FIELDS = (
    "n_agents", "n_polylines", "n_scored", "counter", "runtime", "threads", "batch", "device",
)  # fmt: skip
#: Fields of records about one scene of a dataset (the latency-data suite), written where set.
SCENE_FIELDS = ("source", "scene_id")
#: The field of accuracy broken down by a group of scenes ("breakdown" records).
GROUP_FIELDS = ("group",)
#: Fields of a value that is the mean over several checkpoints (seeds) of one model.
SEED_FIELDS = ("std", "n_seeds")
#: Optional record fields, written only where set: the cost fields, and `session`.
OPTIONAL_FIELDS = (*COST_FIELDS, *SCENE_FIELDS, *GROUP_FIELDS, *SEED_FIELDS, "session")
#: Header fields that say what a run measured: a DIR never mixes runs that differ in one of them.
#: The data are named by content (`content_hash`; the scenes models fitted on are checked by
#: `train_content_hash` when they are loaded), never by how their path is spelled.
IDENTITY = ("task", "split", "content_hash", "map", "settings")
#: The length of a content hash before it digested the scenes themselves (SHA-1 of file names
#: and digests; now `mpbench.data.identity.set_digest`, XXH3-128): such a run cannot resume.
OLD_CONTENT_HASH_LEN = 40
#: Split kinds: a source's own folders, mpbench's hash split, or generated per split (synthetic).
SPLIT_KINDS = ("official", "hash", "generated")


def _fill(old: dict, new: dict) -> None:
    """Add to `old` the keys of `new` it lacks, in nested dicts too."""
    for key, value in new.items():
        if key not in old:
            old[key] = value
        elif isinstance(old[key], dict) and isinstance(value, dict):
            _fill(old[key], value)


def _difference(key: str, there, now) -> str:
    """How an identity field of a run file differs from this run's, for the refusal; a task
    that differs only in its K values is said as `--k` (a record at K=3 is not one at K=6)."""
    if key == "task" and isinstance(there, dict) and isinstance(now, dict):
        from mpbench.core.task import K_VALUES

        ks = [tuple(d.get("ks", K_VALUES)) for d in (there, now)]
        if ks[0] != ks[1] and {**there, "ks": None} == {**now, "ks": None}:
            a, b = (",".join(map(str, k)) for k in ks)
            return f"--k {a} there, {b} now (give --k {a} to add to it)"
    return f"{key} {there!r} there, {now!r} now"


def _shown_file(doc: dict) -> dict:
    """The run file as written: every path in it shown (`mpbench.core.paths`: relative to the
    repository, ../shared/..., or a placeholder for a folder this command's options named), the
    identity fields with no option placeholders, so that resuming compares the same paths; the
    header's notes once each. The run in memory keeps the real paths."""
    from mpbench.core.paths import shown_json

    header = doc["header"]
    identity = {k: shown_json(header[k], {}) for k in IDENTITY if k in header}
    shown = shown_json(doc)
    shown["header"].update(identity)
    shown["header"]["notes"] = list(dict.fromkeys(shown["header"].get("notes") or []))
    return shown


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


@dataclass
class RunHeader:
    """What a run measured (the identity fields) and where (the environment)."""

    data: str  #: the data source spec, e.g. "synthetic" or "av1:/data/sample.tar.xz"
    split: str  #: the evaluated split
    content_hash: str  #: digest of the evaluated scenes (`identity.set_digest` of their digests)
    map: str  #: the --map spec
    settings: dict  #: the metric settings (mpbench.eval.metrics.MetricSettings as a dict)
    task: dict | None = None  #: `mpbench.core.task.Task.to_json()`; None in files before tasks: av1
    split_kind: str | None = None  #: one of SPLIT_KINDS: how `split` was chosen
    train_data: str | None = None  #: the source models are fitted on (`--train`; default data)
    train_split: str = "train"  #: the split of train_data models are fitted on
    n_scenes: int = 0  #: scenes evaluated
    n_excluded: int = 0  #: scenes of the split left out (too few observed or future steps)
    n_with_map: int | None = None  #: evaluated scenes that have a map
    train_content_hash: str | None = None  #: digest of the train split, if a model was fitted
    notes: list[str] = field(default_factory=list)
    mpbench_version: str = __version__
    created: str = field(default_factory=_now)
    command: str | None = None
    git_sha: str | None = None
    git_dirty: bool | None = None
    python: str | None = None
    platform: str | None = None
    cpu: str | None = None
    cores: int | None = None
    threads: dict = field(default_factory=dict)
    packages: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        """A header without a task or training source (a file written before they existed)
        measured the Argoverse 1 task and fitted on its own data."""
        from mpbench.core.task import AV1

        if self.task is None:
            self.task = AV1.to_json()
        if self.train_data is None:
            self.train_data = self.data

    @classmethod
    def new(cls, **identity) -> RunHeader:
        """A header for this process: the identity given, the environment measured now."""
        from mpbench.core.env import environment

        env = environment()
        return cls(
            **identity,
            command=env["command"],
            git_sha=env["git_sha"],
            git_dirty=env["git_dirty"],
            python=env["python"],
            platform=env["platform"],
            cpu=env["cpu"],
            cores=env["cores"],
            threads=thread_settings(),
            packages=env["packages"],
        )

    def identity(self) -> dict:
        """The fields a resumed run must share, paths as the file shows them (`_shown_file`)."""
        from mpbench.core.paths import shown_json

        return {k: shown_json(getattr(self, k), {}) for k in IDENTITY}

    def task_obj(self):
        """The run's `mpbench.core.task.Task` (Argoverse 1's for files written before tasks)."""
        from mpbench.core.task import AV1, Task

        return Task.from_json(self.task) if self.task else AV1

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> RunHeader:
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in known})


@dataclass(frozen=True)
class Record:
    """One number. `value` is NaN where the metric is undefined (DAC without maps)."""

    model: str
    metric: str
    value: float
    k: int | None
    split: str
    n: int  #: scenes the value is over
    kind: str = "accuracy"
    min_criterion: str | None = None  #: how the best of k > 1 modes was chosen, where it applies
    n_agents: int | None = None  #: agents in the profiled scene (cost suites)
    counter: str | None = None  #: the MAC counter ("fvcore", "torch", "thop", "analytic", ...)
    runtime: str | None = None  #: what ran the call ("torch-eager", "onnxruntime", "predict")
    threads: int | None = None  #: intra-op threads the call was allowed
    batch: int | None = None  #: scenes per call
    #: map polylines in the profiled scene, for models that read a map (None: not an axis)
    n_polylines: int | None = None
    device: str | None = None  #: torch device of the call where not the CPU ("cuda:0")
    #: scored agents predicted in the profiled scene (a joint task's cost suites; None: not an axis)
    n_scored: int | None = None
    source: str | None = None  #: the data source of the scene (latency-data: one real scene)
    scene_id: str | None = None  #: the scene a latency-data record times
    group: str | None = None  #: the scenes a breakdown record is over ("class=left")
    std: float | None = None  #: over `n_seeds` checkpoints: `value` is their mean, this the std
    n_seeds: int | None = None  #: checkpoints (seeds) the value is the mean of (None: one)
    #: index into the run file's `sessions` of the invocation that wrote it (set by `add`)
    session: int | None = None

    def to_json(self) -> dict:
        d = asdict(self)
        d["value"] = None if math.isnan(self.value) else float(self.value)
        for f in OPTIONAL_FIELDS:
            if d[f] is None:
                del d[f]
        return d

    @classmethod
    def from_json(cls, d: dict) -> Record:
        value = d.get("value")
        return cls(
            model=d["model"],
            metric=d["metric"],
            value=math.nan if value is None else float(value),
            k=d.get("k"),
            split=d["split"],
            n=int(d["n"]),
            kind=d.get("kind", "accuracy"),
            min_criterion=d.get("min_criterion"),
            **{f: d.get(f) for f in OPTIONAL_FIELDS},
        )


@dataclass(frozen=True)
class RunError:
    """A model that could not be scored: the scene it failed on (None if not one scene's)."""

    model: str
    scene_id: str | None
    message: str
    kind: str = "accuracy"  #: the suite it failed in

    def __str__(self) -> str:
        where = f" on scene {self.scene_id}" if self.scene_id else ""
        suite = "" if self.kind == "accuracy" else f" ({self.kind})"
        return f"{self.model} failed{suite}{where}: {self.message}"


def dumps_run(doc: dict) -> str:
    """A run file's text: indented JSON, with each record on one line of its own (a full run
    holds some 20,000 records: indented one field a line they would triple the file, and a
    line per record still diffs record by record)."""

    def block(value) -> str:
        return json.dumps(value, indent=2).replace("\n", "\n  ")

    parts = []
    for key, value in doc.items():
        if key == "records" and isinstance(value, dict):  # schema 2's rows, a record a line
            text = dumps_rows(value, "  ")
        else:
            text = block(value)
        parts.append(f"  {json.dumps(key)}: {text}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


class RunFile:
    """`DIR/run.json` in memory; every change is written through atomically."""

    def __init__(
        self,
        path: Path,
        header: RunHeader,
        records: list[Record] | None = None,
        errors: list[RunError] | None = None,
        models: dict[str, dict] | None = None,
        sessions: list[dict] | None = None,
        details: dict[str, dict] | None = None,
    ):
        self.path = Path(path)
        self.header = header
        self.records = list(records or [])
        self.errors = list(errors or [])
        self.models = dict(models or {})
        self.sessions = list(sessions or [])
        self.details = dict(details or {})
        self.read_only = False  #: a torchrun rank other than 0 (`follow`): saves nothing
        self.lock: Lock | None = None  #: this process's lock on the folder (`open`)

    # --- opening -------------------------------------------------------------------------
    @classmethod
    def load(cls, path: Path) -> RunFile:
        """Read a run file (`DIR/run.json` or DIR); MpbenchError naming it if it is not one."""
        path = Path(path)
        if path.is_dir():
            path = path / RUN_FILE
        try:
            d = json.loads(path.read_text())
        except FileNotFoundError:
            raise MpbenchError(f"{path}: no such run file") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise MpbenchError(f"{path}: not a readable run file ({e})") from None
        if not isinstance(d, dict) or "schema" not in d or "header" not in d:
            raise MpbenchError(f"{path}: not an mpbench run file (no schema and header)")
        if d["schema"] not in READS:
            raise MpbenchError(
                f"{path}: run file schema {d['schema']}, this mpbench reads "
                + " and ".join(map(str, READS))
            )
        try:
            return cls(
                path,
                RunHeader.from_json(d["header"]),
                [Record.from_json(r) for r in record_dicts(d)],
                [RunError(**e) for e in d.get("errors", [])],
                d.get("models", {}),
                d.get("sessions", []),
                d.get("details", {}),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise MpbenchError(f"{path}: malformed run file ({type(e).__name__}: {e})") from None

    @classmethod
    def open(cls, out: Path, header: RunHeader) -> RunFile:
        """Create `out/run.json`, or resume it if its header measures the same thing.

        A run file of another data source, content hash, split, map or metric settings is
        refused: numbers that do not compare must not share a table. A setting the file lacks
        (it was written before the setting existed), at any depth of the settings (the cost
        suites' are a dict of their own), is taken from `header`. The folder is locked first
        (`mpbench.core.locks`, for as long as the RunFile lives): a folder another process writes is
        refused with one line naming it, since each would rewrite the file from its memory.
        """
        lock = lock_run_folder(Path(out))
        path = Path(out) / RUN_FILE
        session = {
            "started": header.created,
            "command": header.command,
            "git_sha": header.git_sha,
            "git_dirty": header.git_dirty,
        }
        if not path.exists():
            run = cls(path, header, sessions=[session])
            run.lock = lock
            run.save()
            return run
        run = cls.load(path)
        run.lock = lock
        _fill(run.header.settings, header.settings)  # a file older than a setting lacks it
        old, new = run.header.identity(), header.identity()
        diff = [k for k in IDENTITY if old[k] != new[k]]
        if diff:
            what = "; ".join(_difference(k, old[k], new[k]) for k in diff)
            if "content_hash" in diff and len(str(old["content_hash"])) == OLD_CONTENT_HASH_LEN:
                what += " - a hash of its files' names, written before the scenes were hashed"
            raise MpbenchError(
                f"{path} holds another run ({what}): choose another --out "
                "(runs of different data, split, map or settings are never mixed)"
            )
        run.sessions.append(session)
        run.save()
        return run

    @classmethod
    def follow(cls, out: Path) -> RunFile:
        """The run file rank 0 opened, read by another torchrun rank, which never writes it
        (so takes no lock: rank 0 holds it)."""
        run = cls.load(Path(out))
        run.read_only = True
        return run

    # --- reading -------------------------------------------------------------------------
    def done(self, model: str, kind: str = "accuracy") -> bool:
        """Whether `model` has records of `kind` (a model that failed has none)."""
        return any(r.model == model and r.kind == kind for r in self.records)

    def select(self, kind: str = "accuracy") -> list[Record]:
        return [r for r in self.records if r.kind == kind]

    # --- writing -------------------------------------------------------------------------
    def forget(self, names: set[str], kinds: tuple[str, ...]) -> None:
        """Drop the records, errors and details of `kinds` of models `names` and of their
        `MODEL@RUNTIME` rows, so the suites measure them again (`run --redo`: new weights). In
        memory only: the file keeps them until the next model is added, so a run killed
        before then loses nothing."""

        def gone(model: str, kind: str) -> bool:
            return kind in kinds and (model in names or model.partition("@")[0] in names)

        self.records = [r for r in self.records if not gone(r.model, r.kind)]
        self.errors = [e for e in self.errors if not gone(e.model, e.kind)]
        for kind, entries in self.details.items():
            for key in [k for k in entries if gone(k, kind)]:
                del entries[key]

    def add(
        self,
        records: list[Record],
        model_meta: dict[str, dict] | None = None,
        errors: list[RunError] = (),
        details: dict[str, dict] | None = None,
    ) -> None:
        """Add one model's records (its metadata, and `details` as {kind: {key: value}}),
        replacing earlier errors of the models they are for; rewrite the file atomically."""
        names = {r.model for r in records} | {e.model for e in errors} | set(model_meta or {})
        kinds = {r.kind for r in records} | {e.kind for e in errors} or {"accuracy"}
        self.errors = [e for e in self.errors if e.model not in names or e.kind not in kinds]
        here = len(self.sessions) - 1 if self.sessions else None
        self.records += [r if r.session is not None else replace(r, session=here) for r in records]
        self.errors.extend(errors)
        for name, meta in (model_meta or {}).items():  # merged: each suite adds what it knows
            self.models[name] = {**self.models.get(name, {}), **meta}
        for kind, entries in (details or {}).items():
            self.details.setdefault(kind, {}).update(entries)
        self.save()

    def note_threads(self) -> None:
        """Record the thread settings now (torch's are known once a model has loaded it) in
        this session's entry, and in the header during the first session."""
        threads = thread_settings()
        if self.sessions:
            self.sessions[-1]["threads"] = threads
        if len(self.sessions) <= 1:
            self.header.threads = threads

    def add_error(self, error: RunError) -> None:
        """Record that a model failed (replacing its earlier errors) and write the file."""
        self.add([], errors=[error])

    def save(self) -> None:
        if self.read_only:
            return
        atomic_write_text(self.path, dumps_run(_shown_file(self.to_json())))

    def to_json(self) -> dict:
        return {
            "schema": SCHEMA_VERSION,
            "header": self.header.to_json(),
            "sessions": self.sessions,
            "models": self.models,
            "records": to_rows([r.to_json() for r in self.records]),
            "details": self.details,
            "errors": [asdict(e) for e in self.errors],
        }
