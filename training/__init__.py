"""Task, env and pretraining; importing this package registers `FishFastStart-v0` with Gymnasium."""

import gymnasium

if "FishFastStart-v0" not in gymnasium.registry:
    gymnasium.register(id="FishFastStart-v0", entry_point="training.env:FishFastStartEnv")
