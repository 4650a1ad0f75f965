"""What every check looks at: the model as the registry makes it, fitted if it learns, and
synthetic scenes of each checked agent count with the task's maps."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from mpbench.check.settings import SETTINGS, CheckSettings
from mpbench.core.contract import TorchPredictor
from mpbench.core.errors import MpbenchError
from mpbench.core.scene import Scene
from mpbench.core.task import Task


@dataclass
class Subject:
    """A model under check: its registry name and `modes`, its task, the maps it is given and
    `scenes[n]`, the scenes of `n` agents it is checked on."""

    name: str
    model: Any
    task: Task
    modes: int  #: as registered (`register_model(modes=...)`)
    maps: Any
    scenes: dict[int, list[Scene]]
    settings: CheckSettings = SETTINGS
    #: what creating it warned of (random weights: no checkpoint for the task)
    warned: tuple[str, ...] = ()

    @property
    def torch(self) -> bool:
        return isinstance(self.model, TorchPredictor)

    @property
    def counts(self) -> tuple[int, ...]:
        return tuple(self.scenes)

    def counts_text(self) -> str:
        """`1, 7 and 64 agents`."""
        c = [str(n) for n in self.counts]
        return (", ".join(c[:-1]) + " and " + c[-1] if len(c) > 1 else c[0]) + " agents"


def check_scenes(
    task: Task, settings: CheckSettings = SETTINGS, load_options=None
) -> dict[int, list[Scene]]:
    """`settings.scenes_per_count` synthetic scenes of each checked agent count, of `task`
    (`mpbench.profile.inputs.scenes_of`, cached like the latency suite's)."""
    from mpbench.data.bulk import LoadOptions
    from mpbench.profile.inputs import scenes_of

    options = load_options or LoadOptions(progress=False)
    options = replace(options, progress=False)
    return {
        n: scenes_of(n, settings.scenes_per_count, settings.scene_seed, options, task)
        for n in settings.agent_counts
    }


def fit_scenes(task: Task, settings: CheckSettings = SETTINGS, load_options=None) -> list[Scene]:
    """The train split of `synthetic:scenes=N` for `task`: what a model that learns by fitting
    is fitted on before its predictions are checked (their accuracy is not the point)."""
    from mpbench.data.bulk import LoadOptions
    from mpbench.data.sources import load_source

    options = replace(load_options or LoadOptions(), progress=False, task=task)
    spec = f"synthetic:scenes={settings.fit_scenes},seed={settings.fit_seed}"
    return load_source(spec, "train", options).scenes


def open_subject(
    name: str,
    task: Task | str | None = None,
    checkpoint: Path | None = None,
    map_spec: str = "auto",
    load_options=None,
    settings: CheckSettings = SETTINGS,
) -> Subject:
    """Model `name` created through the registry for `task` (None: the default, Argoverse 1's),
    with `checkpoint`'s weights if given, fitted on `fit_scenes` if it has `fit`, and the
    scenes of the check with the maps of `map_spec`. MpbenchError (one line) if it cannot be
    created or fitted: nothing else can be checked then."""
    from mpbench.core.task import resolve_task
    from mpbench.maps.provider import open_maps
    from mpbench.models.registry import create_model, model_info

    task = resolve_task(task)
    info = model_info(name)
    if checkpoint is not None and not Path(checkpoint).is_file():
        raise MpbenchError(f"--checkpoint {checkpoint}: no such file")
    extra = {"checkpoint": Path(checkpoint)} if checkpoint is not None else {}
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model = create_model(name, task=task, **extra)
    except MpbenchError:
        raise
    except Exception as e:
        raise MpbenchError(f"{name}: create_model failed: {type(e).__name__}: {e}") from None
    warned = tuple(dict.fromkeys(str(w.message).splitlines()[0] for w in caught))
    maps = open_maps(map_spec)
    if hasattr(model, "fit"):
        try:
            model.fit(fit_scenes(task, settings, load_options), maps)
        except MpbenchError:
            raise
        except Exception as e:
            raise MpbenchError(f"{name}: fit failed: {type(e).__name__}: {e}") from None
    scenes = check_scenes(task, settings, load_options)
    return Subject(name, model, task, info.modes, maps, scenes, settings, warned)
