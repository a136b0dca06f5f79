"""Live preview of the decay slider: decay the current frame of the cached, deformed result in place."""

from dataclasses import replace

import numpy as np

from ..swell_addon import SwellInputError, decayed_frame
from ..swell_addon.decay import SKIRT_LEAST, ChangeCache, decay_change
from . import cache, grid, image_frames
from .settings import decay_params
from .synthesis import RUNNING

# the current result's frames' full decay changes (ChangeCache): a frame's preview eases its change with its
# neighbours', which a drag of the slider does not change (only how much of it is taken)
_CHANGES = {"result": None, "cache": None}
KEEP_CHANGES = 6


def _changes(ob, deformed, labels, skels, params) -> ChangeCache:
    """The cached changes of the grid's current result (a new cache for another grid, result or decay shape)."""
    result = (ob.name_full, ob.swell.cache_id, ob.swell.result_token, params.sigma_base, params.sigma, params.ring,
              params.grow)
    if _CHANGES["result"] != result:
        _CHANGES["result"], _CHANGES["cache"] = result, ChangeCache(lambda j: decay_change(
            deformed[j], labels[j], {w: line[j] for w, line in skels.items()}, params), keep=KEEP_CHANGES)
    return _CHANGES["cache"]


def cached_result(ob):
    """The grid's cached undecayed result: ``(deformed, labels, skeletons, grow)``, the last the decay's skirt
    the run measured (a result cached before it was kept was baked with the fixed skirt of old,
    :data:`~swell_addon.decay.SKIRT_LEAST`), or None."""
    data = cache.load(ob)
    if "deformed" not in data:
        return None
    skels = {int(i): data["out_skeleton_lines"][k] for k, i in enumerate(data["out_skeleton_ids"])}
    grow = int(np.asarray(data["decay_grow"])) if "decay_grow" in data else SKIRT_LEAST
    return data["deformed"], data["out_labels"], skels, grow


def preview_decay(ob, scene) -> bool:
    """Update the shape key of the scene's current frame to the slider's decay; False if nothing to preview."""
    s = ob.swell
    if not s.is_grid:
        return False
    if s.cache_id in RUNNING:  # a synthesis is replacing the result: nothing to preview until it is done
        return False
    try:
        res = cached_result(ob)
    except SwellInputError:  # a cache that is not this grid's: no preview rather than wrong heights
        return False
    if res is None:
        return False
    deformed, labels, skels, grow = res
    i = scene.frame_current - s.frame_start
    if not 0 <= i < deformed.shape[0]:
        return False
    images = image_frames.uses_images(ob)
    kb = None if images else grid.frame_key(ob, scene.frame_current)
    if not images and kb is None:
        return False
    params = decay_params(s)
    params = replace(params, grow=grow)
    # eased into the frames either side, as Synthesize writes them
    frame = np.asarray(decayed_frame(i, deformed, labels, skels, params,
                                     changes=_changes(ob, deformed, labels, skels, params)))
    if images:
        image_frames.write_frame(ob, i, frame)
    else:
        grid.write_key_heights(kb, frame, cell_size=s.cell_size, height_scale=s.height_scale)
        ob.data.update()
    return True
