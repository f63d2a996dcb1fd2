"""rlrn_common: the helpers every package of rlrn shares, at the bottom of the flow
(``sumo_scenarios`` -> ``rlrn_data`` -> ``rlrn_model`` all import it; it imports none of them):
:mod:`.files` (atomic writes, sha256) and :mod:`.settings` (frozen-dataclass configs from JSON)."""
