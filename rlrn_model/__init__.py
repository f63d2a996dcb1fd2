"""rlrn_model: the RLRN network (Section IV of the paper), its comparison models, staged training,
metrics and predictions. Reads datasets only through :mod:`rlrn_data.reader` (``open_dataset``).

Where each part of Section IV lives:

* behaviour learning (LSTM auto-encoder, BEV CNN, z_i) -> :mod:`rlrn_model.behaviour`
* confidence representation learning (GAT, e_ij, k_i) -> :mod:`rlrn_model.confidence`
* robust navigation policy (p_i, r_o, r_m, r_n, actions) -> :mod:`rlrn_model.policy`
* the named models of Section V-B and their training data -> :mod:`rlrn_model.models`
* the training process (stages 1-4, loss L) -> :mod:`rlrn_model.train`
* mAcc, mCE, mA, mB (Section V-C) -> :mod:`rlrn_model.metrics`

Library use::

    from rlrn_data.reader import open_dataset
    from rlrn_model.train import fit
    from rlrn_model.predict import predict

    ds = open_dataset("data/default")
    record = fit("rlrn-t", ds, "quick", out="runs", cache="cache", seed=0)
    predict(record["run_dir"], ds, "eval", "preds.parquet")

Settings: :mod:`rlrn_model.config` (presets ``tiny``, ``quick``, ``paper``); checkpoints without
pickle: :mod:`rlrn_model.checkpoint`; the command line: :mod:`rlrn_model.cli` (``rlrn-train``);
figures: ``python -m rlrn_model.bench``.
"""
