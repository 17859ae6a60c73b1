"""Triton kernel of the fused sampler: one launch per convolution, its epilogue included.

One kernel, :func:`conv_gemm`, evaluates a 1-D convolution on time-major rows as a matrix product
``y = windows(x) @ W`` (``W (K, N)``, row ``j·C_in + c`` for tap ``j`` and input channel ``c``)
and finishes the layer in the same launch:

- **split-K with a semaphore**: the grid is ``(N tiles, K splits, M tiles)``; each program reads
  one ``(KS, BN)`` block of the weights. At batch 1 the product has 4–16 rows, so the weight read
  is the whole cost; splitting ``K`` puts enough programs on the GPU to read the weights at full
  bandwidth. Each program adds its partial tile
  to a float32 accumulator with atomics and increments the tile's counter; the program that
  arrives last reads the sum, clears the accumulator and the counter for the next launch, and runs
  the epilogue. No second kernel, no partial buffers.
- **epilogues** (``EPI``): ``0`` bias only; ``1`` bias, GroupNorm (statistics per batch element
  and group, float32), Mish, then the FiLM ``scale · y + bias`` (``HAS_FILM``) or a residual add
  (``HAS_RES``) — the columns from ``N_A`` on are a fused 1×1 residual and take bias only, into
  ``out2``; ``2`` bias, then the even/odd halves of the transposed-convolution product written
  to rows ``2s`` and ``2s + 1``; ``3`` bias, then the DDPM/DDIM update of the sample in place
  (:meth:`softact.policy.sampling.UnrolledSampler.combine`).

- **programmatic dependent launch** (``PDL``, Hopper and later): a launch starts while the
  previous one finishes, reads its weight block (which does not depend on the previous layer),
  then waits for the previous launch to complete before reading its input.

Float32 atomics make the order of the split sums vary between runs, so outputs agree with the
reference to rounding, not bit for bit. Imported only where Triton is installed
(:mod:`softact.policy.triton_unet` checks); runs on CUDA, or on CPU tensors under
``TRITON_INTERPRET=1`` (the tests).
"""

from __future__ import annotations

import triton
import triton.language as tl
from triton.language.extra.cuda import gdc_launch_dependents, gdc_wait


@triton.jit
def mish(y):
    """``y · tanh(softplus(y))`` written with one exponential: ``tanh(log(1 + n)) = n(n + 2) / (n(n + 2) + 2)``."""
    n = tl.exp(tl.minimum(y, 20.0))
    q = n * (n + 2.0)
    return y * (q / (q + 2.0))


@triton.jit
def _fence_gpu():
    """``fence.acq_rel.gpu`` in every thread (PTX): orders the thread's memory operations at GPU scope."""
    tl.inline_asm_elementwise("fence.acq_rel.gpu; mov.u32 $0, 0;", "=r", [], dtype=tl.int32, is_pure=False, pack=1)


@triton.jit
def _epilogue(y, rm, rn, m_ok, pid_n, bias_ptr, out_ptr, ldo, out2_ptr, ldo2, gamma_ptr, beta_ptr,
              sf_ptr, g_ptr, ldg, res_ptr, ldr, coef_ptr, noise_ptr, eps, clip_range,
              N: tl.constexpr, N_A: tl.constexpr, T_OUT: tl.constexpr, BM: tl.constexpr, BN: tl.constexpr,
              EPI: tl.constexpr, GC: tl.constexpr, HAS_FILM: tl.constexpr, HAS_RES: tl.constexpr,
              PRED_EPS: tl.constexpr, CLIP: tl.constexpr, DDIM: tl.constexpr, HAS_NOISE: tl.constexpr):
    n_ok = rn < N
    ok = m_ok[:, None] & n_ok[None, :]
    y = y + tl.load(bias_ptr + rn, mask=n_ok, other=0.0)[None, :]
    if EPI == 0:
        tl.store(out_ptr + rm[:, None] * ldo + rn[None, :], y, mask=ok)
    elif EPI == 1:
        if pid_n * BN < N_A:
            seg: tl.constexpr = BM // T_OUT
            ng: tl.constexpr = BN // GC
            y4 = tl.reshape(y, (seg, T_OUT, ng, GC))
            mean = tl.sum(tl.sum(y4, axis=3), axis=1) / (T_OUT * GC)
            d = y4 - mean[:, None, :, None]
            var = tl.sum(tl.sum(d * d, axis=3), axis=1) / (T_OUT * GC)
            y = tl.reshape(d * tl.rsqrt(var + eps)[:, None, :, None], (BM, BN))
            gamma = tl.load(gamma_ptr + rn, mask=n_ok, other=1.0)
            beta = tl.load(beta_ptr + rn, mask=n_ok, other=0.0)
            y = mish(y * gamma[None, :] + beta[None, :])
            if HAS_FILM:
                fo = (rm // T_OUT)[:, None] * ldg + rn[None, :]
                scale = tl.load(sf_ptr + rn, mask=n_ok, other=0.0)[None, :] + tl.load(g_ptr + fo, mask=ok, other=0.0)
                shift = tl.load(sf_ptr + N_A + rn, mask=n_ok, other=0.0)[None, :] + tl.load(g_ptr + N_A + fo, mask=ok, other=0.0)
                y = y * scale + shift
            if HAS_RES:
                y += tl.load(res_ptr + rm[:, None] * ldr + rn[None, :], mask=ok, other=0.0)
            tl.store(out_ptr + rm[:, None] * ldo + rn[None, :], y, mask=ok)
        else:
            tl.store(out2_ptr + rm[:, None] * ldo2 + (rn - N_A)[None, :], y, mask=ok)
    elif EPI == 2:
        odd = (rn >= N_A).to(tl.int32)
        row = 2 * rm[:, None] + odd[None, :]
        tl.store(out_ptr + row * ldo + (rn - odd * N_A)[None, :], y, mask=ok)
    else:
        xo = rm[:, None] * N + rn[None, :]
        x = tl.load(out_ptr + xo, mask=ok, other=0.0)
        sqrt_alpha = tl.load(coef_ptr)
        sqrt_beta = tl.load(coef_ptr + 1)
        coef_x0 = tl.load(coef_ptr + 2)
        coef_xt = tl.load(coef_ptr + 3)
        if PRED_EPS:
            x0 = (x - sqrt_beta * y) / sqrt_alpha
            e = y
        else:
            x0 = y
            e = (x - sqrt_alpha * x0) / sqrt_beta
        if CLIP:
            x0 = tl.minimum(tl.maximum(x0, -clip_range), clip_range)
        if DDIM:
            xn = coef_x0 * x0 + coef_xt * e
        else:
            xn = coef_x0 * x0 + coef_xt * x
            if HAS_NOISE:
                xn = xn + tl.load(coef_ptr + 4) * tl.load(noise_ptr + xo, mask=ok, other=0.0)
        tl.store(out_ptr + xo, xn, mask=ok)


@triton.jit
def conv_gemm(x_ptr, ldx, w_ptr, bias_ptr, acc_ptr, cnt_ptr, out_ptr, ldo, out2_ptr, ldo2, gamma_ptr, beta_ptr,
              sf_ptr, g_ptr, ldg, res_ptr, ldr, coef_ptr, noise_ptr, M, eps, clip_range,
              N: tl.constexpr, N_A: tl.constexpr, K: tl.constexpr, CIN: tl.constexpr, T_IN: tl.constexpr,
              T_OUT: tl.constexpr, STRIDE: tl.constexpr, PAD: tl.constexpr, SPLIT: tl.constexpr,
              BM: tl.constexpr, BN: tl.constexpr, KS: tl.constexpr,
              EPI: tl.constexpr, GC: tl.constexpr, HAS_FILM: tl.constexpr, HAS_RES: tl.constexpr,
              PRED_EPS: tl.constexpr, CLIP: tl.constexpr, DDIM: tl.constexpr, HAS_NOISE: tl.constexpr,
              IEEE: tl.constexpr, PDL: tl.constexpr, FENCE: tl.constexpr):
    """One convolution layer (see the module docstring); float32 activations, weights of any float dtype.

    Program ``(n, k, m)`` multiplies rows ``m·BM …`` of the windows by the weight block
    ``W[k·KS : (k+1)·KS, n·BN : (n+1)·BN]``. Row ``r = b·T_OUT + t`` of the output reads input
    rows ``b·T_IN + t·STRIDE − PAD + j`` (zero outside ``[0, T_IN)``), columns ``c`` of tap ``j``;
    ``ld*`` are row strides in elements. With ``PDL`` (programmatic dependent launch) the program
    reads its weights before waiting for the previous launch, whose outputs it reads after.
    """
    if PDL:
        gdc_launch_dependents()
    pid_n = tl.program_id(0)
    pid_k = tl.program_id(1)
    pid_m = tl.program_id(2)
    rm = pid_m * BM + tl.arange(0, BM)
    rn = pid_n * BN + tl.arange(0, BN)
    m_ok = rm < M
    kk = pid_k * KS + tl.arange(0, KS)
    k_ok = kk < K
    w = tl.load(w_ptr + kk[:, None] * N + rn[None, :], mask=k_ok[:, None] & (rn < N)[None, :], other=0.0)
    if PDL:
        gdc_wait()
    b = rm // T_OUT
    src = (rm % T_OUT)[:, None] * STRIDE - PAD + (kk // CIN)[None, :]
    x_ok = m_ok[:, None] & k_ok[None, :] & (src >= 0) & (src < T_IN)
    xa = tl.load(x_ptr + (b[:, None] * T_IN + src) * ldx + (kk % CIN)[None, :], mask=x_ok, other=0.0)
    if IEEE:
        acc = tl.dot(xa.to(w.dtype), w, input_precision="ieee")
    else:
        acc = tl.dot(xa.to(w.dtype), w)
    if SPLIT == 1:
        _epilogue(acc, rm, rn, m_ok, pid_n, bias_ptr, out_ptr, ldo, out2_ptr, ldo2, gamma_ptr, beta_ptr,
                  sf_ptr, g_ptr, ldg, res_ptr, ldr, coef_ptr, noise_ptr, eps, clip_range,
                  N, N_A, T_OUT, BM, BN, EPI, GC, HAS_FILM, HAS_RES, PRED_EPS, CLIP, DDIM, HAS_NOISE)
    else:
        tile_ok = m_ok[:, None] & (rn < N)[None, :]
        a_ptr = acc_ptr + rm[:, None] * N + rn[None, :]
        tl.atomic_add(a_ptr, acc, mask=tile_ok, sem="relaxed")
        if FENCE:
            _fence_gpu()  # each thread's adds are performed at GPU scope ...
        tl.debug_barrier()  # ... before any thread of the program goes on to the release below
        cid = pid_m * tl.num_programs(0) + pid_n
        arrived = tl.atomic_add(cnt_ptr + cid, 1, sem="acq_rel")
        if arrived == SPLIT - 1:
            if FENCE:
                _fence_gpu()  # every thread reads the sums after the acquire
            total = tl.load(a_ptr, mask=tile_ok, other=0.0, volatile=True)
            tl.debug_barrier()  # every thread has read the sums before any clears them
            tl.store(a_ptr, tl.zeros((BM, BN), dtype=tl.float32), mask=tile_ok)
            tl.atomic_xchg(cnt_ptr + cid, 0)
            _epilogue(total, rm, rn, m_ok, pid_n, bias_ptr, out_ptr, ldo, out2_ptr, ldo2, gamma_ptr, beta_ptr,
                      sf_ptr, g_ptr, ldg, res_ptr, ldr, coef_ptr, noise_ptr, eps, clip_range,
                      N, N_A, T_OUT, BM, BN, EPI, GC, HAS_FILM, HAS_RES, PRED_EPS, CLIP, DDIM, HAS_NOISE)
