"""Keep torch to one thread in tests: the machine is shared."""

import torch

torch.set_num_threads(1)
