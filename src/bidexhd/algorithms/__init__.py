"""BiDexHD teacher RL: IPPO (paper), centralised PPO and MAPPO (baselines) on skrl, plus evaluation."""
