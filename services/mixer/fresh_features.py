"""Act on fresh features only (``fresh_features_only``, docs/design.md#profiles): the seed
keeps acting on its last IBVS command when the tag is lost, and a 2→3 fired on stale features
fires on garbage; with this behaviour IBVS drives only with the tag in view now, and 2→3 needs
it in view (:func:`services.mixer.criteria.next_state`'s ``needs_tag``). Pure, no I/O."""

from __future__ import annotations

from services.mixer.criteria import valid_command
from services.mixer.model import MixerInputs


def fresh_ibvs_command(inputs: MixerInputs) -> tuple[float, float, float] | None:
    """IBVS's (v, ω, ω_p) from this tick's detection, or None: no tag in view now, or no valid
    command from it."""
    if inputs.tag_visible and valid_command(inputs.ibvs_cmd):
        return tuple(float(c) for c in inputs.ibvs_cmd)
    return None
