#!/usr/bin/env python3
"""PyTorch twin of the lstmed model, for side-by-side speed and for loading saved models.

The module below is the same network as `crates/lstmed` (docs/lstmed.md): an encoder
`nn.LSTM`, dropout on the encoder's final hidden states, an optional linear bridge when
N_E != N_D, and a decoder `nn.LSTM` unrolled over the horizon on its own previous prediction
(plus, optionally, the advisory and phase of the step), with a linear head to (speed, error).
Its state-dict names are the names in `model.safetensors` (docs/model-format.md).

Run by hand, not in CI (torch is a large download):

    pip install torch safetensors
    python3 crates/lstmed/python/bench_torch.py            # timings, 2 threads
    python3 crates/lstmed/python/bench_torch.py --model DIR  # also check a saved model loads

It prints the labels of `cargo bench -p lstmed` (benches/lstm.rs) with the median time.
"""

import argparse
import json
import os
import statistics
import time

import torch
from torch import nn

N_INPUTS = 6
N_OUTPUTS = 2
N_KNOWN = 2
F_V, F_ERR = 0, 5


class Lstmed(nn.Module):
    """The encoder-decoder with the lstmed state-dict layout."""

    def __init__(self, n_e=64, n_d=64, layers=1, horizon=5, dropout=0.2, decoder_known=False):
        super().__init__()
        self.horizon = horizon
        self.decoder_known = decoder_known
        self.encoder = nn.LSTM(N_INPUTS, n_e, num_layers=layers, batch_first=True)
        self.dropout = nn.Dropout(dropout)
        if n_e != n_d:
            self.bridge_h = nn.ModuleList(nn.Linear(n_e, n_d) for _ in range(layers))
            self.bridge_c = nn.ModuleList(nn.Linear(n_e, n_d) for _ in range(layers))
        else:
            self.bridge_h = None
            self.bridge_c = None
        n_in = N_OUTPUTS + (N_KNOWN if decoder_known else 0)
        self.decoder = nn.LSTM(n_in, n_d, num_layers=layers, batch_first=True)
        self.head = nn.Linear(n_d, N_OUTPUTS)

    def forward(self, x, known=None):
        """x: [B, history, 6] scaled; known: [B, horizon, 2] scaled. Returns [B, horizon, 2]."""
        _, (h, c) = self.encoder(x)  # [layers, B, n_e] each
        h = self.dropout(h)  # the hidden state only, as in lstmed
        if self.bridge_h is not None:
            h = torch.stack([m(h[k]) for k, m in enumerate(self.bridge_h)])
            c = torch.stack([m(c[k]) for k, m in enumerate(self.bridge_c)])
        prev = x[:, -1, [F_V, F_ERR]]
        outs = []
        state = (h.contiguous(), c.contiguous())
        for k in range(self.horizon):
            u = prev if not self.decoder_known else torch.cat([prev, known[:, k]], dim=1)
            y, state = self.decoder(u.unsqueeze(1), state)
            prev = self.head(y[:, 0])
            outs.append(prev)
        return torch.stack(outs, dim=1)


def load_model(directory):
    """Loads a model directory written by lstmed into an `Lstmed` module (eval mode).

    Returns (module, config dict). The scaler is in config["scaler"] (per-feature min and max
    of the six inputs, in `config["inputs"]` order): scale inputs with (v - min) / (max - min)
    (a zero range counts as 1) and unscale outputs with the speed and error columns.
    """
    from safetensors.torch import load_file

    with open(os.path.join(directory, "config.json"), encoding="utf-8") as f:
        meta = json.load(f)
    if meta.get("format_version") != 1:
        raise ValueError(f"unsupported lstmed format version {meta.get('format_version')}")
    cfg = meta["config"]
    model = Lstmed(
        n_e=cfg["n_e"],
        n_d=cfg["n_d"],
        layers=cfg["layers"],
        horizon=cfg["horizon"],
        dropout=cfg["dropout"],
        decoder_known=cfg["decoder_known"],
    )
    state = load_file(os.path.join(directory, "model.safetensors"))
    model.load_state_dict(state, strict=True)
    model.eval()
    return model, meta


def median_ms(fn, warmup=20, reps=200):
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--model", help="a model directory to load and run once")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(7)
    batch, history, horizon = 64, 30, 5
    for known in (False, True):
        tag = "known" if known else "plain"
        model = Lstmed(decoder_known=known)
        opt = torch.optim.AdamW(model.parameters(), lr=1e-3, weight_decay=1e-2)
        x = torch.rand(batch, history, N_INPUTS)
        k = torch.rand(batch, horizon, N_KNOWN)
        y = torch.rand(batch, horizon, N_OUTPUTS)

        def step():
            model.train()
            opt.zero_grad(set_to_none=True)
            loss = nn.functional.mse_loss(model(x, k), y)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()

        print(f"train_step/b64_ne64_nd64/{tag}  {median_ms(step):.3f} ms")
        model.eval()
        x1, k1 = x[:1], k[:1]

        def infer():
            with torch.no_grad():
                model(x1, k1)

        print(f"infer_b1/torch/{tag}  {median_ms(infer, reps=1000):.4f} ms")
    if args.model:
        m, meta = load_model(args.model)
        cfg = meta["config"]
        with torch.no_grad():
            out = m(torch.rand(1, cfg["history"], N_INPUTS), torch.rand(1, cfg["horizon"], N_KNOWN))
        print(f"loaded {args.model}: output shape {tuple(out.shape)}")


if __name__ == "__main__":
    main()
