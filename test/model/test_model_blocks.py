"""The attention of the transformer blocks: nn.MultiheadAttention's result without its import cost."""

import subprocess
import sys

import pytest
import torch
from torch import nn

from pa_bicoop_ros.model.blocks import attend


@pytest.mark.parametrize("training", [True, False])
def test_attend_gives_what_multihead_attention_gives_with_padding(training):
    torch.manual_seed(0)
    attention = nn.MultiheadAttention(32, 4, batch_first=True).train(training)
    tokens, queries = torch.randn(3, 20, 32), torch.randn(3, 2, 32)
    padding = torch.zeros(3, 20, dtype=torch.bool)
    padding[0, 15:] = True
    padding[2, 3:] = True
    with torch.no_grad():
        for query in (tokens, queries):  # self-attention (one projection) and cross-attention
            expected, _ = attention(query, tokens, tokens, key_padding_mask=padding, need_weights=False)
            torch.testing.assert_close(attend(attention, query, tokens, padding), expected)
            expected, _ = attention(query, tokens, tokens, need_weights=False)
            torch.testing.assert_close(attend(attention, query, tokens), expected)


def test_a_padded_forward_pass_does_not_import_sympy():
    # nn.MultiheadAttention's key padding check imports sympy (0.55 CPU-s) at every process's first
    # inference; a text instruction is always padded to max_tokens.
    probe = (
        "import sys, torch\n"
        "sys.path.insert(0, 'test/model')\n"
        "from model_support import make_views, synthetic_images\n"
        "from pa_bicoop_ros.model.config import load_model_config\n"
        "from pa_bicoop_ros.model.network import PABiCoopNetwork\n"
        "config = load_model_config('tiny')\n"
        "network = PABiCoopNetwork(config, make_views(config)).eval()\n"
        "ids, padding = network.tokenize(['lift the tray'])\n"
        "assert padding.any()\n"
        "with torch.no_grad():\n"
        "    network(synthetic_images(config, 1, torch.Generator()), torch.zeros(1, 12), ids, padding)\n"
        "print('sympy' in sys.modules)\n"
    )
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120,
                            cwd=__file__.rsplit("/test/", 1)[0])
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"
