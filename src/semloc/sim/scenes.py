"""The one rule for the true scene type of a room in a simulation (synthetic events and rendered recordings)."""
from __future__ import annotations

from typing import Optional, Sequence


def scene_of_room(world, m: int, scene_of: Optional[dict] = None, extra: Sequence[str] = ()) -> Optional[str]:
    """The true scene type of supernode ``m`` of ``world``, None when nothing gives one:

    1. its preset ``scene:`` in the map, if given;
    2. else ``scene_of[id]`` (the ``--scene-of ID=SCENE`` option), if given;
    3. else the scene whose name is contained in the supernode id (longest
       match; ``"f0r03_laboratory"`` -> laboratory, ``"garage"`` -> garage),
       among the map's scenes first, then among ``extra`` (e.g. every scene the
       renderer can draw).
    """
    sn = world.supernodes[m]
    if sn.scene is not None:
        return str(sn.scene)
    if scene_of:
        for key in (sn.id, str(sn.id)):
            if key in scene_of:
                return str(scene_of[key])
    sid = str(sn.id).lower()
    for vocabulary in (list(world.scenes), list(extra)):
        hits = [s for s in vocabulary if str(s).lower() in sid]
        if hits:
            return str(max(hits, key=len))
    return None
