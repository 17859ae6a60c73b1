"""Fused low-latency sampler: the whole UNet step as ~30 Triton launches, one per convolution.

The compiled GEMM-layout sampler (:mod:`softact.policy.gemm_unet` under ``torch.compile``) still
runs about 134 kernels per denoising step at batch 1 on an H100: ~30 small matrix products that
read their weights at a quarter of the memory bandwidth and ~100 fused GroupNorm/Mish/FiLM/residual
kernels of 1–2 µs each (``docs/performance.md``). :class:`TritonSampler` evaluates the same network
with one launch of :func:`softact.policy.triton_kernels.conv_gemm` per convolution: split-K for
full-bandwidth weight reads, and the GroupNorm, Mish, FiLM, residual, transposed-convolution
interleave and the DDPM/DDIM update done by the last program of each output tile.

Per residual block that is two launches (conv1 with the 1×1 residual fused as extra columns,
conv2 with the residual add); with the down/upsampling convolutions, the final block and the
projection carrying the sampler update, a paper-size UNet (``down_dims (256, 512, 1024)``) step is
30 launches. The FiLM step terms come from :class:`~softact.policy.fast_sampler.FastSampler`'s
tables; activations are float32 between launches, weights in ``dtype`` (bfloat16 on the GPU).

Requires Triton with programmatic-dependent-launch support (3.4 and later; measured with 3.6,
tested with 3.8's interpreter), a power-of-two horizon, GroupNorm groups of a power-of-two size and
block widths that are multiples of max(group size, 16) (checked when the sampler is built). Sample with :class:`~softact.policy.fast_sampler.CudaGraphSampler`
around it (the launches replay as one CUDA graph). Tested against
:meth:`~softact.policy.fast_sampler.FastSampler.sample` (``tests/policy/test_triton_unet.py``,
in Triton's interpreter on CPU and on CUDA where present).

Shapes: ``cond (B, C)``, samples ``(B, H, Da)``, normalised units.
"""

from __future__ import annotations

import importlib.util
import os
from dataclasses import dataclass
from typing import Any

import torch

from softact.errors import InputError
from softact.policy.fast_sampler import FastSampler, check_sample_inputs
from softact.policy.gemm_unet import GemmConv, GemmConvBlock, GemmResidualBlock, GemmUnet, GemmUpsample
from softact.policy.sampling import Generators, UnrolledSampler
from softact.policy.unet import ConditionalUnet1D


_MIN_KS = 32
"""Fewest K rows per program. With 16 (a 16-deep product) and 4 warps, 64-column tiles summed
nondeterministically wrong in 5–90 of 100 repeats on an H100 (Triton 3.6, with or without fences
or acquire-release adds); 32 and more never did (``tests/policy/test_triton_unet.py`` repeats
every launch but the final update of a paper-size step)."""


def triton_available() -> bool:
    """Whether Triton can be imported (CUDA builds of torch ship it; the CPU build does not)."""
    return importlib.util.find_spec("triton") is not None


def _pow2(n: int) -> bool:
    return n > 0 and n & (n - 1) == 0


def _bias(conv: GemmConv) -> torch.Tensor:
    """The convolution's bias, or zeros where it has none."""
    return conv.bias if conv.bias is not None else conv.weight.new_zeros(conv.weight.shape[0])


def _import_kernels() -> Any:
    """The kernel module; a Triton too old for it (no ``gdc_wait``) is an :class:`InputError` naming the version."""
    try:
        from softact.policy import triton_kernels
    except ImportError as exc:
        import triton

        raise InputError(f"TritonSampler: Triton {triton.__version__} lacks what the kernel uses "
                         f"(triton.language.extra.cuda.gdc_wait, Triton 3.4 and later): {exc}") from exc
    return triton_kernels


def _kn(weight: torch.Tensor, taps: int) -> torch.Tensor:
    """GemmConv weight ``(N, C·k)`` (column ``c·k + j``) → ``(k·C, N)`` (row ``j·C + c``), contiguous."""
    n, ck = weight.shape
    return weight.view(n, ck // taps, taps).permute(2, 1, 0).reshape(ck, n).contiguous()


@dataclass
class _Launch:
    """One ``conv_gemm`` launch: static arguments; the step-dependent ones are filled per step."""

    grid: tuple[int, int, int]
    args: dict[str, Any]
    film_offset: int | None = None  # column of the block's FiLM values in step_film / g
    update: bool = False  # the final projection with the sampler update


class TritonSampler:
    """:class:`~softact.policy.fast_sampler.FastSampler`'s denoising loop with the UNet as fused Triton kernels.

    Args:
        unet: The trained denoiser (not modified).
        sampler: The unrolled DDPM/DDIM steps.
        dtype: Weight dtype: bfloat16 (for speed) or float16 on a GPU; float32 (IEEE products, for
            tests; the only one Triton's CPU interpreter computes correctly).
        target_programs: Programs to aim for per launch when choosing the K split (default: twice
            the GPU's multiprocessor count; 4 on CPU, enough to exercise the split reduction).
        max_tile: Most weight elements one program reads (a power of two ≥ 256; a program reads
            at least 32 rows whatever this says).
        num_warps: Triton warps per program.
        pdl: Programmatic dependent launch (each launch reads its weights while the previous one
            finishes); default: on for CUDA devices of compute capability 9.0 and later.
        fence: Every thread also fences (``fence.acq_rel.gpu``) around the split-K semaphore. Off by
            default: the barrier plus the counter's acquire-release add already order the sums
            (the CUTLASS semaphore pattern); on measured no difference in results and cost ~0.03 ms
            per step on an H100.

    Raises:
        InputError: Triton is missing or too old, an option is out of range, or the UNet's shapes are
            outside what the kernel covers (all checked here, before the first sample).
    """

    def __init__(self, unet: ConditionalUnet1D, sampler: UnrolledSampler, *, dtype: torch.dtype = torch.bfloat16,
                 target_programs: int | None = None, max_tile: int = 16384, num_warps: int = 4, pdl: bool | None = None,
                 fence: bool = False) -> None:
        if not triton_available():
            raise InputError("TritonSampler: needs the 'triton' package (installed with CUDA builds of torch)")
        device = unet.step_encoder[1].weight.device
        cuda = device.type == "cuda"
        if not cuda and os.environ.get("TRITON_INTERPRET") != "1":
            raise InputError(f"TritonSampler: needs a CUDA device (the UNet is on {device}); on a CPU only Triton's "
                             "interpreter runs the kernels (set TRITON_INTERPRET=1 before importing triton; slow, for tests)")
        if dtype not in (torch.bfloat16, torch.float16, torch.float32):
            raise InputError(f"dtype: expected torch.bfloat16, torch.float16 or torch.float32, got {dtype}")
        if not cuda and dtype != torch.float32:
            raise InputError(f"dtype: Triton's CPU interpreter computes {dtype} products wrongly; use torch.float32 on a CPU")
        self._kernels = _import_kernels()
        if target_programs is None:
            target_programs = 2 * torch.cuda.get_device_properties(device).multi_processor_count if cuda else 4
        if not _pow2(max_tile) or max_tile < 256:
            raise InputError(f"max_tile: expected a power of two >= 256, got {max_tile}")
        if target_programs < 1:
            raise InputError(f"target_programs: expected >= 1, got {target_programs}")
        if num_warps not in (1, 2, 4, 8):
            raise InputError(f"num_warps: expected 1, 2, 4 or 8, got {num_warps}")
        if pdl is None:
            pdl = cuda and torch.cuda.get_device_capability(device)[0] >= 9
        if pdl and not cuda:
            raise InputError("pdl: programmatic dependent launch needs a CUDA device")
        if fence and not cuda:
            raise InputError("fence: PTX fences need a CUDA device")
        self.target_programs, self.max_tile, self.pdl = target_programs, max_tile, bool(pdl)
        self.fence = bool(fence)
        self.launch_opts: dict[str, Any] = {"num_warps": num_warps}
        if self.pdl:
            self.launch_opts["launch_pdl"] = True
        self.fast = FastSampler(unet, sampler, dtype=dtype, layout="gemm")
        self.net: GemmUnet = self.fast.net  # type: ignore[assignment]
        self.sampler = sampler
        self.dtype = dtype
        self.input_dim = unet.input_dim
        self.global_cond_dim = unet.global_cond_dim
        self.down_factor = unet.down_factor
        self.step_film = self.fast.step_film
        self._weights: dict[tuple[int, int], tuple[torch.Tensor, torch.Tensor]] = {}
        self._plans: dict[tuple[int, int], tuple[list[_Launch], dict[str, torch.Tensor]]] = {}
        # The channel checks do not depend on the batch or horizon: plan the smallest problem once
        # (and drop it) so that a UNet the kernel cannot run fails here, not at the first sample.
        _Planner(self, 1, self.down_factor).build()

    def weight_kn(self, weight: torch.Tensor, taps: int) -> torch.Tensor:
        """``_kn(weight, taps)``, made once per weight and shared by every batch size's plan."""
        key = (id(weight), taps)
        if key not in self._weights:  # the entry holds the weight, so its id is not reused
            self._weights[key] = (weight, _kn(weight, taps))
        return self._weights[key][1]

    # ---- plan --------------------------------------------------------------------------------

    def _plan(self, batch: int, horizon: int) -> tuple[list[_Launch], dict[str, torch.Tensor]]:
        key = (batch, horizon)
        if key not in self._plans:
            self._plans[key] = _Planner(self, batch, horizon).build()
        return self._plans[key]

    # ---- sampling ----------------------------------------------------------------------------

    @torch.no_grad()
    def sample(self, cond: torch.Tensor, x: torch.Tensor, *, step_noise: torch.Tensor | None = None,
               generator: Generators = None) -> torch.Tensor:
        """Denoise the initial noise ``x (B, H, Da)`` conditioned on ``cond (B, C)`` (as :meth:`FastSampler.sample`).

        Args:
            cond: Global condition ``(B, C)`` (the flattened normalised observation window), on the
                sampler's device.
            x: Initial Gaussian noise ``(B, H, Da)``, normalised units, on the sampler's device;
                ``H`` a power of two divisible by the UNet's down factor.
            step_noise: ``(S, B, H, Da)`` DDPM step noise (ignored by DDIM); drawn from ``generator``
                when None.
            generator: Source of ``step_noise``: one generator, or one per batch row.

        Returns:
            The denoised sequence ``(B, H, Da)``, float32 (a copy of the sampler's working buffer).

        Raises:
            InputError: A shape or device that does not fit, naming the argument.
        """
        steps = self.sampler.steps
        step_noise = check_sample_inputs(self, cond, x, step_noise, generator)
        if step_noise is not None:  # the kernel reads each step's noise as contiguous (B·H, Da) float32 rows
            step_noise = step_noise.contiguous()
        b, h, _ = x.shape
        launches, bufs = self._plan(b, h)
        g = bufs["g"]
        g.copy_(self.fast.film(cond))
        xs = bufs["x"]
        xs.copy_(x.reshape(b * h, -1))
        for i, s in enumerate(steps):
            noise = None if step_noise is None or s.std is None or self.sampler.kind != "ddpm" else step_noise[i]
            for ln in launches:
                self.launch(ln, self.step_film[i], self.fast.coef[i], noise)
        return xs.view(b, h, -1).clone()

    def launch(self, ln: _Launch, step_film: torch.Tensor, coef: torch.Tensor, noise: torch.Tensor | None) -> None:
        """Run one planned launch for a step: its FiLM table row ``(F,)``, update scalars ``(8,)`` and noise (or None).

        ``ln`` is one entry of a plan (``_plan(batch, horizon)[0]``); :meth:`sample` runs them all
        per step. Public for tests and profiling of single launches.
        """
        conv_gemm = self._kernels.conv_gemm
        args = ln.args
        if ln.film_offset is not None:
            args = {**args, "sf_ptr": step_film[ln.film_offset:]}
        if ln.update:
            args = {**args, "coef_ptr": coef, "noise_ptr": args["out_ptr"] if noise is None else noise, "HAS_NOISE": noise is not None}
        conv_gemm[ln.grid](**args, **self.launch_opts)


class _Planner:
    """Walks the GEMM-layout UNet once for a batch size and horizon: buffers and launch arguments."""

    def __init__(self, ts: TritonSampler, batch: int, horizon: int) -> None:
        if not _pow2(horizon):
            raise InputError(f"TritonSampler: horizon {horizon} must be a power of two (GroupNorm tiles hold whole sequences)")
        self.ts, self.batch, self.horizon = ts, batch, horizon
        self.device = ts.step_film.device
        self.launches: list[_Launch] = []
        self.bufs: dict[str, torch.Tensor] = {}
        self.max_acc, self.max_tiles = 1, 1
        self.film_cols = 0
        self.ieee = ts.dtype == torch.float32

    def alloc(self, rows: int, cols: int) -> torch.Tensor:
        return torch.zeros((rows, cols), device=self.device, dtype=torch.float32)

    def gemm(self, x: torch.Tensor, t_in: int, t_out: int, weight_kn: torch.Tensor, bias: torch.Tensor, cin: int,
             stride: int, pad: int, *, epi: int, out: torch.Tensor, n_a: int | None = None, out2: torch.Tensor | None = None,
             norm: GemmConvBlock | None = None, film: bool = False, res: torch.Tensor | None = None,
             update: bool = False) -> _Launch:
        """Add one launch; ``x``/``out``/``out2``/``res`` are 2-D float32 views (rows ``b·T + t``)."""
        k_total, n = weight_kn.shape
        n_a = n if n_a is None else n_a
        # The update epilogue addresses the sample and the step noise as contiguous (M, N) rows.
        assert epi != 3 or out.stride(0) == n, "the sample buffer of the update must be contiguous"
        m = self.batch * t_out
        bm = max(16, t_out)
        if epi == 1:
            assert norm is not None
            gc = n_a // norm.groups
            if not _pow2(gc):
                raise InputError(f"TritonSampler: GroupNorm group size {gc} ({n_a} channels, {norm.groups} groups) must be a power of two")
            bn = max(gc, 16)
            if n_a % bn or n % bn:
                raise InputError(f"TritonSampler: {n_a} channels are not a multiple of the {bn}-column tile "
                                 f"(whole GroupNorm groups of {gc}, at least 16 columns)")
        else:
            gc = 1
            bn = 64 if n >= 64 else max(16, 1 << (n - 1).bit_length())
        n_tiles, m_tiles = -(-n // bn), -(-m // bm)
        # K rows per program: a power of two giving about target_programs programs, at most
        # max_tile weight elements per program (they sit in registers until the product).
        ks = 1 << max(0, (k_total * n_tiles * m_tiles // self.ts.target_programs).bit_length() - 1)
        ks = max(_MIN_KS, min(ks, self.ts.max_tile // bn, 1 << (k_total - 1).bit_length()))
        split = -(-k_total // ks)
        self.max_acc = max(self.max_acc, m_tiles * bm * n)
        self.max_tiles = max(self.max_tiles, n_tiles * m_tiles)
        dummy = out
        sampler = self.ts.sampler
        args: dict[str, Any] = dict(
            x_ptr=x, ldx=x.stride(0), w_ptr=weight_kn, bias_ptr=bias, acc_ptr=None, cnt_ptr=None,
            out_ptr=out, ldo=out.stride(0), out2_ptr=dummy if out2 is None else out2, ldo2=0 if out2 is None else out2.stride(0),
            gamma_ptr=dummy if norm is None else norm.gamma, beta_ptr=dummy if norm is None else norm.beta,
            sf_ptr=dummy, g_ptr=self.bufs["g"][:, self.film_cols:], ldg=self.bufs["g"].stride(0),
            res_ptr=dummy if res is None else res, ldr=0 if res is None else res.stride(0),
            coef_ptr=dummy, noise_ptr=dummy, M=m, eps=1e-5 if norm is None else float(norm.eps),
            clip_range=float(sampler.clip_range),
            N=n, N_A=n_a, K=k_total, CIN=cin, T_IN=t_in, T_OUT=t_out, STRIDE=stride, PAD=pad, SPLIT=split,
            BM=bm, BN=bn, KS=ks, EPI=epi, GC=gc, HAS_FILM=film, HAS_RES=res is not None,
            PRED_EPS=sampler.prediction_type == "epsilon", CLIP=bool(sampler.clip), DDIM=sampler.kind == "ddim",
            HAS_NOISE=False, IEEE=self.ieee, PDL=self.ts.pdl, FENCE=self.ts.fence)
        ln = _Launch(grid=(n_tiles, split, m_tiles), args=args, film_offset=self.film_cols if film else None, update=update)
        self.launches.append(ln)
        return ln

    def conv(self, conv: GemmConv, x: torch.Tensor, t_in: int, out: torch.Tensor | None = None) -> tuple[torch.Tensor, int]:
        """A plain convolution (downsampling): returns its output view and length."""
        t_out = (t_in + 2 * conv.pad - conv.k) // conv.stride + 1
        out = self.alloc(self.batch * t_out, conv.weight.shape[0]) if out is None else out
        self.gemm(x, t_in, t_out, self.ts.weight_kn(conv.weight, conv.k), _bias(conv), x.shape[1], conv.stride, conv.pad, epi=0, out=out)
        return out, t_out

    def upsample(self, up: GemmUpsample, x: torch.Tensor, t: int, out: torch.Tensor | None = None) -> tuple[torch.Tensor, int]:
        out = self.alloc(self.batch * 2 * t, up.cout) if out is None else out
        self.gemm(x, t, t, self.ts.weight_kn(up.weight, 3), up.bias, x.shape[1], 1, 1, epi=2, out=out, n_a=up.cout)
        return out, 2 * t

    def residual(self, blk: GemmResidualBlock, x: torch.Tensor, t: int, out: torch.Tensor | None = None) -> torch.Tensor:
        c = blk.out_channels
        out = self.alloc(self.batch * t, c) if out is None else out
        h1 = self.alloc(self.batch * t, c)
        conv1 = blk.block1.conv
        if blk.fused is not None:
            res = self.alloc(self.batch * t, c)
            self.gemm(x, t, t, self.ts.weight_kn(blk.fused_weight, conv1.k), blk.fused_bias, x.shape[1], 1, conv1.pad, epi=1, out=h1,
                      n_a=c, out2=res, norm=blk.block1, film=True)
        else:
            if blk.residual is None:
                res = x
            else:
                res, _ = self.conv(blk.residual, x, t)
            self.gemm(x, t, t, self.ts.weight_kn(conv1.weight, conv1.k), _bias(conv1), x.shape[1], conv1.stride, conv1.pad, epi=1, out=h1,
                      norm=blk.block1, film=True)
        self.film_cols += 2 * c
        conv2 = blk.block2.conv
        self.gemm(h1, t, t, self.ts.weight_kn(conv2.weight, conv2.k), _bias(conv2), c, conv2.stride, conv2.pad, epi=1, out=out,
                  norm=blk.block2, res=res)
        return out

    def build(self) -> tuple[list[_Launch], dict[str, torch.Tensor]]:
        net, b = self.ts.net, self.batch
        self.bufs["g"] = self.alloc(b, self.ts.step_film.shape[1])
        x = self.bufs["x"] = self.alloc(b * self.horizon, net.input_dim)
        n_down, n_up = len(net.down), len(net.up)
        # Up stage u reads [h, skip of down stage n_down − 1 − u]: both producers write into one buffer.
        lengths = [self.horizon >> i for i in range(n_down)]
        cats = []
        for u, (r1, _, _) in enumerate(net.up):
            cin = r1.block1.conv.weight.shape[1] // r1.block1.conv.k
            cats.append(self.alloc(b * lengths[n_down - 1 - u], cin))
        skip_width = [net.down[n_down - 1 - u][1].out_channels for u in range(n_up)]

        def cat_h(u: int) -> torch.Tensor | None:
            return cats[u][:, : cats[u].shape[1] - skip_width[u]] if u < n_up else None

        def cat_skip(u: int) -> torch.Tensor | None:
            return cats[u][:, cats[u].shape[1] - skip_width[u]:] if u < n_up else None

        h, t = x, self.horizon
        for level, (r1, r2, ds) in enumerate(net.down):
            h = self.residual(r1, h, t)
            h = self.residual(r2, h, t, out=cat_skip(n_down - 1 - level))
            if isinstance(ds, GemmConv):
                h, t = self.conv(ds, h, t)
        for i, r in enumerate(net.mid):
            h = self.residual(r, h, t, out=cat_h(0) if i == len(net.mid) - 1 else None)
        for u, (r1, r2, us) in enumerate(net.up):
            h = self.residual(r1, cats[u], t)
            h = self.residual(r2, h, t)
            h, t = self.upsample(us, h, t, out=cat_h(u + 1))
        fb = net.final_block
        hf = self.alloc(b * t, fb.conv.weight.shape[0])
        self.gemm(h, t, t, self.ts.weight_kn(fb.conv.weight, fb.conv.k), _bias(fb.conv), h.shape[1], 1, fb.conv.pad, epi=1, out=hf, norm=fb)
        proj = net.final_proj
        self.gemm(hf, t, t, self.ts.weight_kn(proj.weight, proj.k), _bias(proj), hf.shape[1], 1, proj.pad, epi=3, out=x, update=True)
        if self.film_cols != self.ts.step_film.shape[1]:
            raise InputError(f"TritonSampler: walked {self.film_cols} FiLM columns, the tables have {self.ts.step_film.shape[1]}")
        return self.finish()

    def finish(self) -> tuple[list[_Launch], dict[str, torch.Tensor]]:
        """Allocate the shared split-K accumulator and tile counters (zero; each launch leaves them zero)."""
        acc = self.bufs["acc"] = self.alloc(1, self.max_acc)
        cnt = self.bufs["cnt"] = torch.zeros(self.max_tiles, device=self.device, dtype=torch.int32)
        for ln in self.launches:
            ln.args["acc_ptr"], ln.args["cnt_ptr"] = acc, cnt
        return self.launches, self.bufs
