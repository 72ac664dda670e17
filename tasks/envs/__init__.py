"""The Gymnasium environments (registered by `import binpick`): `binpick/BinPick-v0` (one
step = one pick attempt with an estimator in the loop) and `binpick/BinPickEEF-v0` (end-effector delta
actions)."""
