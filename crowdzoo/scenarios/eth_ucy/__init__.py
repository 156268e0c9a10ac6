"""ETH-UCY pedestrian tracks as crowdzoo episodes: reader, resampling, episodes, manifest and statistics.

The data are the five ETH-UCY scenes of trajectory prediction (ETH and HOTEL: Pellegrini et al., "You'll never
walk alone", ICCV 2009; UNIV and ZARA: Lerner et al., "Crowds by example", CGF 2007), in the world coordinates of
the Social-GAN ``datasets.zip`` (Gupta et al., CVPR 2018). They cannot ship with crowdzoo; see
`crowdzoo.scenarios.data_dir` for where they are looked for. Episodes are built as in HiCrowd (Zhu et al.): a
segment of a recording with dense interaction, and a robot that must cross the scene's dominant pedestrian flow.

Scenes and recordings
    ======  ==========================================  ================================================
    scene   recording(s)                                time base
    ======  ==========================================  ================================================
    eth     ``ewap_original/seq_eth/obsmat.txt`` when   0.4 s per 6 video frames (the original ETH
            present, else ``raw/all_data/biwi_eth.txt`` annotation). ``biwi_eth.txt`` carries the same frame
                                                        ids resampled to steps of 10, so one of its steps is
                                                        10/6 × 0.4 s ≈ 0.667 s, not the 0.4 s the trajectory
                                                        benchmarks assume (read at 0.4 s its median speed is
                                                        2.45 m/s; at the real time base 1.47 m/s).
    hotel   ``raw/all_data/biwi_hotel.txt``             0.4 s per 10 frames, its real rate (HiCrowd's public
                                                        code replays HOTEL at 0.6× speed; crowdzoo does not).
    univ    ``students001.txt`` + ``students003.txt``   0.4 s per 10 frames (25 fps video)
    zara1   ``crowds_zara01.txt``                       0.4 s per 10 frames
    zara2   ``crowds_zara02.txt``                       0.4 s per 10 frames
    ======  ==========================================  ================================================

    ``uni_examples.txt`` and ``crowds_zara03.txt`` are not used, for training or test: they are not among the
    five benchmark scenes, so using them would make the training episodes come from other recordings than the
    test episodes (uni_examples also rarely has five pedestrians at once: 3.7 per frame on average, 9 at most).

Resampling
    Every track (one pedestrian of one recording) is linearly interpolated, within the track only, onto the
    control grid ``t_k = k · dt`` (``DEFAULT.world.dt`` = 0.1 s), ``t = 0`` at the recording's first frame. A
    pedestrian is active from the first grid step at or after its first observation to the last grid step at
    or before its last observation (no extrapolation). Velocities are `finite_difference_velocities` of the
    resampled track. Tracks with a single observation cannot be resampled; they are skipped and counted
    (`Recording.skipped_single`; biwi_hotel has none, the original ETH annotation has none). Everything else
    in a file is used or raises an error naming file and line.

Episodes (HiCrowd)
    - Start: a step on the 0.4 s annotation grid of a recording at which at least
      ``EpisodeRules.min_humans_at_start`` (5) pedestrians are active, so the episode has dense interaction
      from its first step.
    - Robot start and goal: the scene's dominant flow axis u is the principal axis of all recorded velocities
      (of pedestrians faster than ``DEFAULT.grouping.static_speed``); n is perpendicular to it. The start and
      goal are drawn uniformly from two bands on opposite sides of the flow: across it, between the 5 % and
      20 % quantiles of the pedestrians' positions along n and between the 80 % and 95 % quantiles; along it,
      between the 20 % and 80 % quantiles of positions along u. Which band holds the start is a coin flip. A
      draw is kept only where pedestrians were recorded (both points in a 0.5 m cell that some pedestrian
      visited: the scene's walkable extent), and only if no recorded pedestrian comes within
      ``DEFAULT.world.collision_distance`` of the start during the first ``EpisodeRules.start_clear_time``
      (1 s), so a robot that stands still that long is not hit (an impossible start is redrawn). The robot
      faces its goal. Time limit: `straight_line_time_limit` with ``DEFAULT.robot.v_max`` and
      ``DEFAULT.world.timeout_factor`` (3×).
    - The whole window, steps 0 … max_steps, lies inside its split's time range of the recording.
    - Sets: the manifest holds 5,000 training and 500 test windows, split evenly over the five scenes. The test
      range of each recording is its last 20 % in time (the same range as Social-GAN's ``raw/val`` files);
      training windows lie entirely before it. Train and test therefore share no start frame and no (time,
      position) sample; a pedestrian walking across the boundary appears in both, cut at it. The validation
      set is the last 20 % of each recording's train range (`split_bounds`, `time_split`): the manifest's
      train windows wholly inside it, at most 100 per scene (476), while train keeps those wholly before it
      (3,627); windows across the cut are in neither. Start frames are used in a seeded
      random order and repeat only once every start frame of the split has been used (UNIV's short test range
      holds fewer start frames than its 100 test episodes).
    - Pedestrians of an episode are those active at some step of its window; ``human_goals`` is each one's
      last recorded position inside the episode's split (its destination) and ``human_pref_speed`` its mean
      recorded speed there (path length over duration), so no split carries another's destinations.

Manifest
    `build_manifest` writes only episode descriptors (scene, recording, start frame and step, robot start and
    goal, time limit, seed) plus the sha256 of every source file; no pedestrian position. The shipped manifest
    ``crowdzoo/data/eth_ucy_manifest.json.gz`` was generated with `write_manifest` (seed
    ``MANIFEST_SEED``) and is what every method evaluates on. `episodes` builds `Episode` objects from it on
    demand; a data folder whose files differ from those the manifest was built from raises
    `ManifestMismatchError` naming the scene.

Cache
    The resampled recordings are cached as ``.npz`` under ``$CROWDZOO_CACHE/eth_ucy/`` (default
    ``~/.cache/crowdzoo/eth_ucy/``), keyed by each source file's path, size and mtime and by dt, and kept in
    memory for the process once read; ``CROWDZOO_CACHE=off`` keeps only the memory (`crowdzoo.cache`).
"""

from crowdzoo.scenarios.eth_ucy.episodes import DATASET, EthUcyEpisodes, episodes
from crowdzoo.scenarios.eth_ucy.manifest import (
    MANIFEST_PATH,
    MANIFEST_SEED,
    MANIFEST_VERSION,
    SPLITS,
    VAL_FRACTION,
    VAL_PER_SCENE,
    EpisodeRules,
    ManifestMismatchError,
    SceneGeometry,
    build_manifest,
    load_manifest,
    scene_geometry,
    split_bounds,
    time_split,
    write_manifest,
)
from crowdzoo.cache import CACHE_ENV_VAR
from crowdzoo.scenarios.eth_ucy.reading import SCENES, TrackTable, read_tracks
from crowdzoo.scenarios.eth_ucy.recording import (
    Recording,
    cache_dir,
    clear_memory_cache,
    load_scene,
    resample_tracks,
)
from crowdzoo.scenarios.eth_ucy.stats import PAPER_HUMANS_PER_EPISODE, format_stats, median_speed, stats

__all__ = [
    "CACHE_ENV_VAR", "DATASET", "MANIFEST_PATH", "MANIFEST_SEED", "MANIFEST_VERSION", "PAPER_HUMANS_PER_EPISODE",
    "SCENES", "SPLITS", "VAL_FRACTION", "VAL_PER_SCENE", "split_bounds", "time_split", "EpisodeRules", "EthUcyEpisodes", "ManifestMismatchError", "Recording", "SceneGeometry",
    "TrackTable", "build_manifest", "cache_dir", "clear_memory_cache", "episodes", "format_stats", "load_manifest",
    "load_scene", "median_speed", "read_tracks", "resample_tracks", "scene_geometry", "stats", "write_manifest",
]
