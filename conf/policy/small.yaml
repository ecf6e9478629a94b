# CPU default: small GroupNorm ResNet (used only with camera observations), 128-unit LSTM.
