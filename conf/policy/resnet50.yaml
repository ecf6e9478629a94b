# The paper's policy: ResNet-50 visual encoder, 2-layer LSTM with 512 units. The paper's main text
# says 512 units, its appendix 128; 512 is taken because it matches the stated ~13M parameters
# better (10.95M here, against 6.91M with 128).
visual_encoder: resnet50
visual_base_width: 32
visual_feature_dim: 512
hidden_size: 512
critic_hidden: 512
