"""rlrn_data: SUMO-backed ghost-vehicle datasets for RLRN (Conquering Ghosts, Sections III and V-A).

Flow: :mod:`.scenario` (which SUMO files) -> :mod:`.sim` (libsumo, state histories) ->
:mod:`.collector` (scenes, :mod:`.labels`, :mod:`.ghosts`, :mod:`.raster` over :mod:`.network`) ->
:mod:`.writer` / :mod:`.build` (shards, manifest, resume, lock) -> :mod:`.reader` (batches of
tensors), :mod:`.validate`, :mod:`.inspect`, :mod:`.card`. Settings: :mod:`.config`; the shard
schema: :mod:`.schema`; the command line: :mod:`.cli` (``rlrn-data``). Nothing here imports
``rlrn_model``.
"""
