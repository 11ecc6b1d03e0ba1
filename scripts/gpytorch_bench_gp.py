#!/usr/bin/env python3
"""GPyTorch on `naohrl bench gp`'s task, for the comparison in docs/results.md ("The exact
GP fit against GPyTorch"). Needs torch and gpytorch (pip install torch gpytorch numpy).

    naohrl bench gp --export-dir gp-task
    python3 scripts/gpytorch_bench_gp.py gp-task [constant|zero] [iterations] [rounds]

Exact GP (float64, Cholesky at every size), SE-ARD kernel with a scale, Gaussian noise,
length scales started at 5, torch.optim.LBFGS with a strong Wolfe line search, one thread.
Prints the LML (nats, total) and the held-out RMSE relative to std(y) after each round of
`iterations` L-BFGS iterations.
"""
import sys
import time

import gpytorch
import numpy as np
import torch

task = sys.argv[1]
mean_kind = sys.argv[2] if len(sys.argv) > 2 else "constant"
iterations = int(sys.argv[3]) if len(sys.argv) > 3 else 100
rounds = int(sys.argv[4]) if len(sys.argv) > 4 else 1
torch.set_num_threads(1)
torch.set_default_dtype(torch.float64)
train = np.loadtxt(f"{task}/train_2000.csv", delimiter=",")
test = np.loadtxt(f"{task}/test.csv", delimiter=",")
x, y = torch.tensor(train[:, :-1]), torch.tensor(train[:, -1])
xt, yt = torch.tensor(test[:, :-1]), torch.tensor(test[:, -1])
std = yt.std(unbiased=False).item()


class Model(gpytorch.models.ExactGP):
    def __init__(self, likelihood):
        super().__init__(x, y, likelihood)
        self.mean = gpytorch.means.ConstantMean() if mean_kind == "constant" else gpytorch.means.ZeroMean()
        self.cov = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel(ard_num_dims=x.shape[1]))

    def forward(self, inputs):
        return gpytorch.distributions.MultivariateNormal(self.mean(inputs), self.cov(inputs))


likelihood = gpytorch.likelihoods.GaussianLikelihood()
model = Model(likelihood)
model.cov.base_kernel.lengthscale = 5.0
mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
optimiser = torch.optim.LBFGS(model.parameters(), lr=1.0, max_iter=iterations,
                              line_search_fn="strong_wolfe", history_size=10)
start = time.time()
with gpytorch.settings.max_cholesky_size(10**6), gpytorch.settings.cholesky_jitter(1e-8):
    def closure():
        optimiser.zero_grad()
        loss = -mll(model(x), y)
        loss.backward()
        return loss

    for r in range(rounds):
        model.train()
        likelihood.train()
        optimiser.step(closure)
        with torch.no_grad():
            lml = mll(model(x), y).item() * len(y)
            model.eval()
            likelihood.eval()
            pred = likelihood(model(xt)).mean
        rmse = ((pred - yt) ** 2).mean().sqrt().item() / std
        print(f"{mean_kind} mean, round {r + 1} ({iterations} iterations each): LML {lml:.2f}, "
              f"held-out RMSE {rmse:.4f}·std(y), {time.time() - start:.1f} s", flush=True)
