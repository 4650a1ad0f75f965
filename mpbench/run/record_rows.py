"""The records block of a run file: the field names once, then one row of values a record.

Schema 1 wrote each record as a dict, its field names repeated on every line: a run of every
suite at the AV2 task (some 20,000 records) took 5.6 MB. Schema 2 writes

```
"records": {"fields": ["model", "metric", "value", ...],
            "rows": [["vectornet", "minFDE", 2.29, 6, 500, "accuracy", "test", "fde", 0], ...]}
```

one row a line (so a diff still goes record by record), its values in the order of `fields`,
trailing unset (null) values left off: the same run takes 3.3 MB. `record_dicts` gives the
records of either schema as dicts, for code that reads run.json without mpbench's `RunFile`.
"""

from __future__ import annotations

import json

#: The order of a row's values: the fields every record has, then the optional ones by how often
#: they are set (so that trailing unset values, left off, are the common case).
ROW_FIELDS = (
    "model", "metric", "value", "k", "n", "kind", "split", "min_criterion", "session",
    "n_agents", "runtime", "threads", "batch", "counter", "n_polylines", "n_scored", "device",
    "source", "scene_id", "group", "std", "n_seeds",
)  # fmt: skip
#: Fields a record dict always has, null or not (the others are absent where unset).
ALWAYS = ("model", "metric", "value", "k", "split", "n", "kind", "min_criterion")


def to_rows(records: list[dict]) -> dict:
    """Record dicts (`Record.to_json`: unset optional fields absent) as a schema-2 block; a
    field not in `ROW_FIELDS` (one added to `Record` since) goes after them, never dropped."""
    extra = sorted({f for r in records for f in r} - set(ROW_FIELDS))
    names = (*ROW_FIELDS, *extra)
    rows = []
    for r in records:
        row = [r.get(f) for f in names]
        while row and row[-1] is None:
            row.pop()
        rows.append(row)
    return {"fields": list(names), "rows": rows}


def from_rows(block: dict) -> list[dict]:
    """A schema-2 block's records as dicts, unset optional fields absent (as schema 1 wrote
    them); KeyError or TypeError if the block is not one."""
    names = block["fields"]
    records = []
    for row in block["rows"]:
        if len(row) > len(names):
            raise ValueError(f"a row of {len(row)} values for {len(names)} fields")
        values = dict(zip(names[: len(row)], row, strict=True))
        always = {f: values.get(f) for f in ALWAYS}
        records.append({**always, **{f: v for f, v in values.items() if v is not None}})
    return records


def record_dicts(doc: dict) -> list[dict]:
    """The records of a parsed run.json of schema 1 (a list of dicts) or 2 (`to_rows`)."""
    block = doc.get("records", [])
    return block if isinstance(block, list) else from_rows(block)


def dumps_rows(block: dict, indent: str) -> str:
    """A schema-2 block as JSON text, one row a line, nested at `indent`."""
    inner = indent + "  "
    rows = ",\n".join(inner + "  " + json.dumps(row) for row in block["rows"])
    rows_text = "[\n" + rows + "\n" + inner + "]" if block["rows"] else "[]"
    return (
        "{\n"
        + f'{inner}"fields": {json.dumps(block["fields"])},\n'
        + f'{inner}"rows": {rows_text}\n'
        + indent
        + "}"
    )
