# A compact MF-HPPO for the shipped aoi_demo policy (a few MB): hidden and LSTM 128 wide.
hidden: 128
lstm_size: 128
