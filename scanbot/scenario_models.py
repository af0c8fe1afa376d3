"""The catalogue models a scenario uses: its objects and the models its clutter draws from
(scanbot.sim.clutter), checked before any work."""

from __future__ import annotations

from scanbot.config import Scenario
from scanbot.errors import ScanbotError
from scanbot.models import model_names


def distractor_models(scenario: Scenario) -> list[str]:
    """The models the clutter draws its distractors from: ``clutter.models``, else every
    catalogue model but the target's."""
    c = scenario.clutter
    if c.models:
        return list(c.models)
    return [n for n in model_names() if n != scenario.target.model]


def scenario_models(scenario: Scenario) -> list[str]:
    """Every model a scan of the scenario shows (the objects', then the clutter's)."""
    names = [o.model for o in scenario.objects]
    return names + (distractor_models(scenario) if scenario.clutter.count else [])


def check_clutter(scenario: Scenario) -> None:
    """The clutter settings that cannot work, refused before any work with the key named: an
    unknown model, or no model to draw from."""
    c = scenario.clutter
    if not c.count:
        return
    known = model_names()
    for i, name in enumerate(c.models):
        if name not in known:
            raise ScanbotError(
                f"'clutter.models[{i}]' names an unknown model '{name}': known models are "
                f"{', '.join(sorted(known))} (scanbot add-model adds one)"
            )
    if not distractor_models(scenario):
        raise ScanbotError(
            "clutter.count asks for distractors, but the catalogue holds no model but the target's: "
            "name some in 'clutter.models'"
        )
