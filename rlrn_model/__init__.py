"""rlrn_model: the RLRN network (Section IV of the paper), its comparison models, staged training,
metrics and predictions. Reads datasets only through :mod:`rlrn_data.reader`.

Where each part of Section IV lives:

* behaviour learning (LSTM auto-encoder, BEV CNN, z_i) -> :mod:`rlrn_model.behaviour`
* confidence representation learning (GAT, e_ij, k_i) -> :mod:`rlrn_model.confidence`
* robust navigation policy (p_i, r_o, r_m, r_n, actions) -> :mod:`rlrn_model.policy`
* the named models of Section V-B and their training data -> :mod:`rlrn_model.models`
* the training process (stages 1-4, loss L) -> :mod:`rlrn_model.train`
* mAcc, mCE, mA, mB (Section V-C) -> :mod:`rlrn_model.metrics`
"""
