"""The checklist `mpbench check` prints: one item per check, passed, failed, warned or skipped,
each with one line that says what was found and, for a failure, what to change."""

from __future__ import annotations

from dataclasses import dataclass, field

PASS, FAIL, WARN, SKIP = "pass", "fail", "warn", "skip"
#: The mark each status prints with.
MARKS = {PASS: "✓", FAIL: "✗", WARN: "!", SKIP: "-"}
#: Exit status of `mpbench check`: every check passed (warnings allowed) or some failed. An
#: MpbenchError before any check (an unknown model, a bad option) exits 2 like every command.
EXIT_OK, EXIT_FAILED = 0, 1


@dataclass(frozen=True)
class Item:
    """One check's outcome: `name` (what was checked), `status` and its one line."""

    name: str
    status: str
    line: str

    def __post_init__(self) -> None:
        if self.status not in MARKS:
            raise ValueError(f"check status must be one of {sorted(MARKS)}, got {self.status!r}")

    def text(self) -> str:
        """`✗ name: line`, on one line (newlines in `line` joined)."""
        one = " ".join(part.strip() for part in self.line.splitlines() if part.strip())
        return f"{MARKS[self.status]} {self.name}: {one}"


@dataclass
class Checklist:
    """Every check run on one model, in order."""

    model: str
    task: str
    items: list[Item] = field(default_factory=list)

    def add(self, name: str, status: str, line: str) -> Item:
        item = Item(name, status, line)
        self.items.append(item)
        return item

    @property
    def failures(self) -> list[Item]:
        return [i for i in self.items if i.status == FAIL]

    @property
    def warnings(self) -> list[Item]:
        return [i for i in self.items if i.status == WARN]

    @property
    def ok(self) -> bool:
        """No check failed (warnings and skips allowed)."""
        return not self.failures

    def first_failure(self) -> str | None:
        """The first failure's line as `name: line`, for one-line errors (`run`)."""
        bad = self.failures
        return None if not bad else bad[0].text().split(" ", 1)[1]

    def text(self) -> str:
        """The checklist as printed: a title, one line per item, and a summary line."""
        head = f"mpbench check {self.model} (task {self.task})"
        counts = {s: sum(i.status == s for i in self.items) for s in MARKS}
        summary = (
            f"{counts[PASS]} passed, {counts[FAIL]} failed, "
            f"{counts[WARN]} warning{'' if counts[WARN] == 1 else 's'}, "
            f"{counts[SKIP]} skipped"
        )
        return "\n".join([head, *(i.text() for i in self.items), summary]) + "\n"

    def exit_status(self) -> int:
        return EXIT_OK if self.ok else EXIT_FAILED
