"""The models of section 4: the LSTM from scratch, the deep BLSTM, prior motion and the CVAE, and their windows."""
