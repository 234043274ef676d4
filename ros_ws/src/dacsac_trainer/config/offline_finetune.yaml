# Side-by-side runs of docs/offline.md (from scratch vs offline -> online fine-tuning): the periodic
# deterministic evaluation both arms use. default.yaml plus this; with `dacsac train --resume` only the
# eval and offline sections of a --config apply (the rest is the checkpoint's own config).
#   dacsac train --world env1 --episodes 150 --seed S --config <this file>
#   dacsac train --resume runs/offline/off200/checkpoint.pt --world env1 --episodes 150 --seed S --config <this file>
eval:
  every_episodes: 25
  episodes: 50
