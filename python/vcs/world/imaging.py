"""How a real camera takes its pictures: light that drifts, white balance, a nudged tripod,
JPEG, and a person reaching into the view.

The simulator's renders are perfect, and a real camera's next picture never equals its last.
:class:`Imaging` says what the camera does to each picture of a scene after it is rendered and
before :meth:`~vcs.world.BaseScene.observe` returns it, in the order a camera does it: the
light on the scene (exposure and white balance), where the camera points (a fixed nudge and a
per-picture jitter), what stands in front of the robot (a distractor), the sensor's noise
(the scene's ``noise_std``), then the compression of the image topic.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from vcs.errors import InputError
from vcs.sense.jpeg import compress

__all__ = ["Imaging"]

#: The colour of the distractor, a bare forearm under indoor light (RGB).
_SKIN = (224, 172, 140)


@dataclass(frozen=True)
class Imaging:
    """What the camera does to every picture it takes (the default: nothing).

    Parameters
    ----------
    exposure : float, default=1.0
        Gain on every channel (the scene's ``brightness`` multiplies it).
    exposure_drift : float, default=0.0
        Each picture's gain is further drawn uniformly from ``[1 - d, 1 + d]``: auto-exposure
        that never settles.
    white_balance : (float, float, float), default=(1, 1, 1)
        Gain per channel, RGB.
    shift : (float, float), default=(0, 0)
        The camera nudged: the picture moves by ``(dx, dy)`` pixels (right, down).
    rotation : float, default=0.0
        The camera turned about the image centre, in degrees (counter-clockwise).
    jitter : float, default=0.0
        Each picture is further moved by ``(dx, dy)`` drawn uniformly from ``[-j, j]``
        pixels: a tripod on a table people lean on.
    jpeg_quality : int, optional
        JPEG-compress every picture at this quality (1 to 100), as a ROS
        ``CompressedImage`` topic does.
    distractors : float, default=0.0
        Share of the pictures in which a person's forearm reaches in from an edge of the
        view, a second moving body in front of the robot.
    """

    exposure: float = 1.0
    exposure_drift: float = 0.0
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    shift: tuple[float, float] = (0.0, 0.0)
    rotation: float = 0.0
    jitter: float = 0.0
    jpeg_quality: int | None = None
    distractors: float = 0.0

    def __post_init__(self) -> None:
        wb = tuple(float(g) for g in self.white_balance)
        shift = tuple(float(s) for s in self.shift)
        if len(wb) != 3 or len(shift) != 2:
            raise InputError(
                f"white_balance needs 3 gains and shift 2 offsets, got {self.white_balance}, "
                f"{self.shift}"
            )
        numbers = [self.exposure, self.exposure_drift, *wb, *shift, self.rotation, self.jitter]
        if not all(np.isfinite(numbers)):
            raise InputError(f"Imaging needs finite numbers, got {self}")
        if self.exposure <= 0 or min(wb) <= 0 or not 0 <= self.exposure_drift < 1:
            raise InputError(
                "need exposure > 0, white_balance gains > 0 and 0 <= exposure_drift < 1; got "
                f"{self.exposure}, {wb}, {self.exposure_drift}"
            )
        if self.jitter < 0 or not 0 <= self.distractors <= 1:
            raise InputError(
                f"need jitter >= 0 and 0 <= distractors <= 1, got {self.jitter}, {self.distractors}"
            )
        if self.jpeg_quality is not None and not 1 <= int(self.jpeg_quality) <= 100:
            raise InputError(f"jpeg_quality must be 1 to 100, got {self.jpeg_quality}")
        object.__setattr__(self, "white_balance", wb)
        object.__setattr__(self, "shift", shift)

    @property
    def is_ideal(self) -> bool:
        """Whether the camera leaves the renders as they are."""
        return self == Imaging()

    def replace(self, **changes: object) -> Imaging:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    # -- what the camera does -----------------------------------------------------------------

    def light(self, brightness: float, rng: np.random.Generator) -> NDArray[np.float32]:
        """The gain on each channel of one picture, ``(3,)``."""
        gain = brightness * self.exposure
        if self.exposure_drift > 0:
            gain *= 1.0 + rng.uniform(-self.exposure_drift, self.exposure_drift)
        return np.asarray(self.white_balance, dtype=np.float32) * np.float32(gain)

    def move(self, image: NDArray[np.float32], rng: np.random.Generator) -> NDArray[np.float32]:
        """The picture as the nudged, turned and jittered camera sees it (the floor beyond the
        old border is what was at the border)."""
        dx, dy = self.shift
        if self.jitter > 0:
            jx, jy = rng.uniform(-self.jitter, self.jitter, size=2)
            dx, dy = dx + jx, dy + jy
        if dx == 0 and dy == 0 and self.rotation == 0:
            return image
        h, w = image.shape[:2]
        centre = ((w - 1) / 2.0, (h - 1) / 2.0)
        warp = np.asarray(cv2.getRotationMatrix2D(centre, self.rotation, 1.0), np.float64)
        warp[:, 2] += np.array([dx, dy])
        return np.asarray(
            cv2.warpAffine(
                image, warp, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
            ),
            dtype=np.float32,
        )

    def distract(self, image: NDArray[np.float32], rng: np.random.Generator) -> None:
        """With probability :attr:`distractors`, paint a forearm reaching in from an edge,
        a tenth of the view wide and a third to a half of it long, in place."""
        if self.distractors <= 0 or rng.random() >= self.distractors:
            return
        h, w = image.shape[:2]
        side = int(rng.integers(4))
        along = rng.uniform(0.15, 0.85)
        start = [(along * w, -0.05 * h), (w * 1.05, along * h), (along * w, h * 1.05),
                 (-0.05 * w, along * h)][side]  # fmt: skip
        inward = np.array([(0.0, 1.0), (-1.0, 0.0), (0.0, -1.0), (1.0, 0.0)][side])
        turn = rng.uniform(-0.6, 0.6)
        c, s = np.cos(turn), np.sin(turn)
        direction = np.array([c * inward[0] - s * inward[1], s * inward[0] + c * inward[1]])
        length = rng.uniform(0.33, 0.5) * max(h, w)
        end = np.asarray(start) + length * direction
        scale = 16  # sub-pixel end points, as OpenCV draws with `shift`
        p0 = tuple(int(round(x * scale)) for x in start)
        p1 = tuple(int(round(x * scale)) for x in end)
        width = max(2, int(round(0.1 * max(h, w))))
        colour = tuple(float(x) * rng.uniform(0.85, 1.1) for x in _SKIN)
        cv2.line(image, p0, p1, colour, width, cv2.LINE_AA, 4)

    def compress(self, image: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """The picture after JPEG compression at :attr:`jpeg_quality` (unchanged without)."""
        if self.jpeg_quality is None:
            return image
        return np.ascontiguousarray(compress(image, int(self.jpeg_quality)))

    def take(
        self,
        render: NDArray[np.uint8],
        *,
        brightness: float,
        noise_std: float,
        rng: np.random.Generator,
    ) -> NDArray[np.uint8]:
        """One camera's picture of a render ``(H, W, 3)``: light, pointing, distractor,
        sensor noise, compression."""
        gain = self.light(brightness, rng)
        if noise_std == 0 and self.is_ideal and brightness == 1.0:
            return render
        out = render.astype(np.float32)
        out = self.move(out, rng)
        self.distract(out, rng)
        out *= gain
        if noise_std > 0:
            out += rng.standard_normal(out.shape, dtype=np.float32) * np.float32(noise_std)
        return self.compress(np.clip(np.rint(out), 0, 255).astype(np.uint8))
