"""rlrn_data: SUMO-backed ghost-vehicle datasets for RLRN (Conquering Ghosts, Sections III and V-A).

Flow: :mod:`.scenario` (which SUMO files) -> :mod:`.sim` (libsumo, state histories) ->
:mod:`.egos` (the expert at every ego) -> :mod:`.scene` (one scene builder:
neighbours, histories, ghost context, BEV base, model row) -> :mod:`.collector` (dataset rows: :mod:`.labels`,
:mod:`.ghosts`, :mod:`.raster` over :mod:`.network`) and :mod:`.loop` (the closed loop, with :mod:`.drivers` at the wheel) ->
:mod:`.writer` / :mod:`.build` (shards, manifest, resume, lock) -> :mod:`.reader` (batches of
tensors), :mod:`.validate`, :mod:`.inspect`, :mod:`.card`. Settings: :mod:`.config`; the shard
schema: :mod:`.schema`; the command line: :mod:`.cli` (``rlrn-data``). Nothing here imports
``rlrn_model``.
"""
