"""Replayed pedestrians (the *offline* setting): they follow their recorded tracks and do not react.

For ETH-UCY the track is the real recording resampled to the control step; for the synthetic dataset it is the
generated constant-velocity track. A pedestrian is in the scene while its track is active.

A preferred velocity given as an action overrides the replay for that step: the pedestrian moves by
``action · dt`` from where it is. At the next step without an action it is back on its recorded track.

On the map scenarios the tracks are those of the robot-free ORCA-with-obstacles crowd
(`crowdzoo.scenarios.maps.record_tracks`), so replayed pedestrians keep off the walls as that crowd did; an
action moves a pedestrian without regard to the map (it is not ORCA), as it moves it without regard to others.
"""

from __future__ import annotations

import numpy as np


class ReplayHumans:
    """The `HumanBehaviour` that plays `Episode.human_positions` back."""

    name = "replay"

    def reset(self, world, env_ids: np.ndarray) -> None:
        world.human_pos[env_ids] = world.track_pos[env_ids, 0]
        world.human_vel[env_ids] = world.track_vel[env_ids, 0]
        world.human_active[env_ids] = world.track_active[env_ids, 0]

    def step(self, world, pref_override, override):
        B = world.num_envs
        rows = np.arange(B)
        t1 = np.minimum(world.t + 1, world.T - 1)
        pos = world.track_pos[rows, t1].copy()
        vel = world.track_vel[rows, t1].copy()
        active = world.track_active[rows, t1].copy()
        if override is not None and pref_override is not None:
            sel = override & world.human_active
            moved = world.human_pos + pref_override * world.config.world.dt
            pos = np.where(sel[..., None], moved, pos)
            vel = np.where(sel[..., None], pref_override, vel)
            active = active | sel
        return pos, vel, active
