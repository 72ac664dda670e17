"""Log-domain Sinkhorn optimal transport with a dustbin row and column (SuperGlue-style)."""

from __future__ import annotations

import torch


def log_sinkhorn_dustbin(scores: torch.Tensor, dustbin: torch.Tensor, iterations: int = 20) -> torch.Tensor:
    """Log assignment matrix (B, M+1, N+1) for similarity scores (B, M, N).

    Marginals: every real row and column carries mass 1, the dustbin row carries N and the dustbin column
    M, so that all mass can flow to the dustbins when nothing matches. Computed in float32.
    """
    scores = scores.float()
    batch, m, n = scores.shape
    bins_col = dustbin.float().expand(batch, m, 1)
    bins_row = dustbin.float().expand(batch, 1, n)
    corner = dustbin.float().expand(batch, 1, 1)
    couplings = torch.cat([torch.cat([scores, bins_col], -1), torch.cat([bins_row, corner], -1)], 1)
    norm = -torch.log(torch.tensor(float(m + n), device=scores.device))
    log_mu = torch.cat(
        [norm.expand(m), (torch.log(torch.tensor(float(n), device=scores.device)) + norm)[None]]
    )
    log_nu = torch.cat(
        [norm.expand(n), (torch.log(torch.tensor(float(m), device=scores.device)) + norm)[None]]
    )
    log_mu, log_nu = log_mu[None].expand(batch, -1), log_nu[None].expand(batch, -1)
    u = torch.zeros_like(log_mu)
    v = torch.zeros_like(log_nu)
    for _ in range(iterations):
        u = log_mu - torch.logsumexp(couplings + v.unsqueeze(1), dim=2)
        v = log_nu - torch.logsumexp(couplings + u.unsqueeze(2), dim=1)
    return couplings + u.unsqueeze(2) + v.unsqueeze(1) - norm
