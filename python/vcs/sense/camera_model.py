"""The camera as the sightings saw it, and every later picture brought back to it.

A real camera's next picture never equals its last: exposure and white balance drift, the
tripod is nudged, the sensor is noisy. The sightings fix one camera; a picture taken later
is compared with them only after it is brought back to that camera:

* **where it points**: the picture is registered to the sightings' background (translation
  and a small rotation, coarse-to-fine Gauss-Newton with the light refit at each step) on
  the *still* pixels, those whose appearance no pose changes: the floor the robot never
  covers and the base it always covers; the strip the moved camera no longer sees is the
  background there;
* **the light**: a gain and an offset per channel, fit robustly on the same pixels, undone;
* **clipped channels**: read as the sightings' colour they can be;
* **the noise**: the picture's own, measured on them against the background (not assumed to
  be the sightings'), where the features look when it is compressed.

Where the still pixels show no texture (a plain floor), a nudge cannot be seen and none is
corrected; :attr:`CameraModel.registrable` says which. When the background still differs
after the correction (the camera moved farther than it corrects, the light changed in one
part of the scene, something new is in view where the robot never goes), the correction
names the change and its size in one line (:attr:`Correction.problem`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._validation import check_images
from vcs.errors import InputError
from vcs.sense.features import robust_std
from vcs.sense.jpeg import chroma_sharpness, compress, jpeg_quality

__all__ = ["CameraModel", "Compression", "Correction", "REMEDY", "UNSEEN_NOISE", "features_noise"]

#: Grey levels of noise a real camera's picture is taken to carry at least, beyond the
#: sightings', when its acceptance is judged: what the still pixels of a plain floor do not
#: show and vcs does not model (demosaicing, a JPEG that keeps its colour at full resolution;
#: a JPEG that subsamples it is found and judged apart, vcs.irep.compressed_query). JPEG at
#: quality 70 of a 64 x 64 render read as about 3.5 (benches/camera_changes.py).
UNSEEN_NOISE = 4.0

#: What to do when the camera changed beyond repair.
REMEDY = (
    "re-shoot the empty workspace, babble a few hundred sightings with the camera as it is "
    "now and refit (vcs.refit), or put the camera back"
)
#: Pixels of the robot's reach grown by this much before the rest counts as still: a
#: silhouette's antialiased rim and a nudged camera's worth.
_REACH_MARGIN = 2
#: A pixel the robot covers in at least this share of the sightings is its fixed base.
_BASE_SHARE = 0.995
#: A motion is corrected only where the still pixels pin it to this many pixels (at the
#: image's corners for a turn) under the sightings' noise, or 2 grey levels if less.
_PRECISION = 0.1
_MIN_NOISE = 2.0
#: Stray pixels (differing like foreground where the robot never goes) a picture may have
#: before its background is called changed: noise speckle is fewer, a person's arm more.
_STRAY_SHARE = 0.004
_STRAY_MIN = 12
#: A picture bleeds colour when its colour edges are less than this share as sharp as the
#: sightings' (JPEG 4:2:0 at quality 95 to 50: 0.40 to 0.55 of them; sensor noise: above 1).
_BLEED_SHARPNESS = 0.7
#: Distinct clipped colours a picture's clipped pixels are read back for (the rest keep
#: their lower bound): a render has a handful, a real camera's highlights a few hundred.
_UNCLIP_COLOURS = 512


@dataclass(frozen=True)
class Compression:
    """How a JPEG picture was taken: compressed at ``quality`` after the light fell as
    ``gain * sightings' + offset`` per channel (:attr:`Correction.compression`)."""

    quality: int
    gain: NDArray[np.float64]
    offset: NDArray[np.float64]

    def imitate(self, images: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """Sightings ``(N, H, W, 3)`` as this camera would have taken them and
        :meth:`CameraModel.correct` brought them back: lit, compressed, the light undone."""
        if np.allclose(self.gain, 1.0) and np.allclose(self.offset, 0.0):
            return compress(images, self.quality)
        taken = compress(relit(images, self.gain, self.offset), self.quality)
        return unlit(taken, self.gain, self.offset)


@dataclass(frozen=True)
class Correction:
    """One picture brought back to the sightings' camera (:meth:`CameraModel.correct`).

    Attributes
    ----------
    image : ndarray of shape (H, W, 3), uint8
        The picture as the sightings' camera would have taken it.
    gain, offset : ndarray of shape (3,)
        The light found, per channel: ``picture = gain * sightings' + offset``.
    shift : ndarray of shape (2,)
        ``(dx, dy)`` pixels the picture's content lies right of and below the sightings'.
    rotation : float
        Degrees the picture is turned from the sightings' (counter-clockwise).
    noise_std : float
        The picture's sensor noise in grey levels, measured on the still pixels.
    stray : int
        Pixels where the robot never goes that still differ like foreground.
    jpeg_quality : int or None
        The quality the picture was JPEG-compressed at, where it bleeds colour as the
        sightings did not (:meth:`CameraModel.bleeds_colour`); None otherwise.
    problem : str or None
        One line naming a change the correction cannot repair, and what to do.
    """

    image: NDArray[np.uint8]
    gain: NDArray[np.float64]
    offset: NDArray[np.float64]
    shift: NDArray[np.float64]
    rotation: float
    noise_std: float
    stray: int
    jpeg_quality: int | None
    problem: str | None

    @property
    def compression(self) -> Compression | None:
        """How the picture was compressed, where it was: its JPEG quality and the light it
        was taken under (:class:`Compression`)."""
        if self.jpeg_quality is None:
            return None
        return Compression(self.jpeg_quality, self.gain, self.offset)

    @property
    def moved(self) -> float:
        """How far the picture's corners lie from where the sightings' are, in pixels."""
        h, w = self.image.shape[:2]
        return float(
            np.hypot(*self.shift) + math.radians(abs(self.rotation)) * 0.5 * np.hypot(h, w)
        )


class CameraModel:
    """The sightings' camera: its empty workspace, the pixels no pose changes, its noise.

    Parameters
    ----------
    background : array_like of shape (H, W, 3), uint8
        The empty workspace as the sightings' camera saw it.
    robot_share : array_like of shape (H, W)
        The share of the sightings whose robot silhouette covers each pixel.
    noise_std : float
        The sightings' own sensor noise, in grey levels.
    threshold : float, default=40
        Grey levels of difference above which a pixel is foreground (the background
        subtraction's threshold).
    max_shift : float, optional
        The farthest a picture's corners may have moved and be corrected, in pixels;
        default 10% of the larger image side (6.4 px at 64 x 64, 64 at 480 x 640).
    """

    def __init__(
        self,
        background: ArrayLike,
        robot_share: ArrayLike,
        noise_std: float,
        *,
        threshold: float = 40.0,
        max_shift: float | None = None,
    ) -> None:
        if np.ndim(background) != 3:
            raise InputError(
                f"background must be one (H, W, 3) picture, got {np.shape(background)}"
            )
        bg = check_images(background, "background", single=True)[0]
        share = np.asarray(robot_share, dtype=np.float64)
        if share.shape != bg.shape[:2]:
            raise InputError(f"robot_share is {share.shape}, the background {bg.shape[:2]}")
        self.background = bg
        self.threshold = float(threshold)
        self.noise_std = float(noise_std)
        h, w = bg.shape[:2]
        self.max_shift = 0.1 * max(h, w) if max_shift is None else float(max_shift)
        reach = cv2.dilate(
            (share > 0).astype(np.uint8), np.ones((2 * _REACH_MARGIN + 1,) * 2, np.uint8)
        ).astype(bool)
        #: Pixels the robot never comes near: only the camera and the light change them.
        self.floor: NDArray[np.bool_] = ~reach
        #: The floor and the fixed base: what registration and the light are fit on.
        self.still: NDArray[np.bool_] = self.floor | (share >= _BASE_SHARE)
        self._grey = cv2.cvtColor(bg, cv2.COLOR_RGB2GRAY).astype(np.float32)
        #: The colours the sightings show, most common first (:meth:`from_sightings`): what a
        #: channel the new picture clips at 255 is read as.
        self.palette: NDArray[np.uint8] = np.unique(bg.reshape(-1, 3), axis=0)
        #: How sharp the sightings' colour edges are beside their brightness edges
        #: (:func:`~vcs.sense.jpeg.chroma_sharpness`; NaN: unknown, as without
        #: sightings): a picture far blurrier in colour bleeds it (:meth:`bleeds_colour`).
        self.chroma_sharpness = float("nan")
        self._observe()

    def _observe(self) -> None:
        shift, turn = self._observable()
        #: Whether a nudge of the camera shows in the still pixels (a plain floor shows
        #: none), and whether a turn does (texture far from the centre).
        self.registrable = shift
        self.turn_registrable = turn

    @classmethod
    def from_sightings(
        cls,
        images: ArrayLike,
        masks: ArrayLike,
        background: ArrayLike,
        *,
        threshold: float = 40.0,
    ) -> CameraModel:
        """The camera of a set of sightings ``(N, H, W, 3)`` with their silhouettes
        ``(N, H, W)`` and background ``(H, W, 3)``: the noise is measured on a few of them."""
        imgs = check_images(images, "images")
        share = np.asarray(masks, dtype=bool).mean(axis=0)
        model = cls(background, share, 0.0, threshold=threshold)
        model.palette = _palette(imgs)
        step = max(1, len(imgs) // 16)
        model.noise_std = float(np.median([model.measure_noise(im) for im in imgs[::step][:16]]))
        sharpness = [chroma_sharpness(im) for im in imgs[::step][:16]]
        if np.isfinite(sharpness).any():
            model.chroma_sharpness = float(np.nanmedian(sharpness))
        model._observe()  # under the noise now known
        return model

    # -- what the still pixels show --------------------------------------------------------

    def _information(self) -> NDArray[np.float64]:
        """How well the still pixels pin each motion (x, y, turn): the Gauss-Newton normal
        matrix of :meth:`_register` at no motion, in grey levels squared."""
        gx = cv2.Sobel(self._grey, cv2.CV_32F, 1, 0, ksize=3) / 8.0
        gy = cv2.Sobel(self._grey, cv2.CV_32F, 0, 1, ksize=3) / 8.0
        ys, xs = np.nonzero(self.still)
        h, w = self._grey.shape
        dx, dy = xs - (w - 1) / 2.0, ys - (h - 1) / 2.0
        ix, iy = gx[ys, xs].astype(np.float64), gy[ys, xs].astype(np.float64)
        jac = np.stack([ix, iy, -dy * ix + dx * iy], axis=1)
        return jac.T @ jac

    def _observable(self) -> tuple[bool, bool]:
        """Whether the still pixels show a shift, and a turn, to :data:`_PRECISION`."""
        info = self._information()
        h, w = self._grey.shape
        sigma = max(self.noise_std, _MIN_NOISE)
        shift = float(np.linalg.eigvalsh(info[:2, :2])[0]) >= (sigma / _PRECISION) ** 2
        # A turn by theta moves the corners by theta * half the diagonal.
        arm = 0.5 * math.hypot(h, w)
        # The turn's information once the shift is fit too (its Schur complement).
        turn_info = float(info[2, 2] - info[2, :2] @ np.linalg.pinv(info[:2, :2]) @ info[:2, 2])
        turn = shift and turn_info >= (sigma * arm / _PRECISION) ** 2
        return shift, bool(turn)

    def bleeds_colour(self, image: ArrayLike) -> bool:
        """Whether a picture ``(H, W, 3)`` keeps its colour at a coarser resolution than the
        sightings did (JPEG's subsampled chroma): its colour edges are less than
        :data:`_BLEED_SHARPNESS` as sharp as theirs beside its brightness edges. Its
        silhouettes then lose the bleed (:func:`~vcs.sense.jpeg.drop_colour_bleed`).
        Sightings compressed as the picture is bleed as much: nothing to take out."""
        sharpness = chroma_sharpness(check_images(image, "image", single=True)[0])
        return bool(sharpness < _BLEED_SHARPNESS * self.chroma_sharpness)

    def measure_noise(
        self, image: NDArray[np.uint8], where: NDArray[np.bool_] | None = None
    ) -> float:
        """Sensor noise of a picture already brought back to the sightings' camera, in grey
        levels: the robust spread of its still pixels (those of ``where``, default all)
        about the background."""
        still = self.still if where is None else self.still & where
        r = (image.astype(np.float32) - self.background.astype(np.float32))[still]
        if r.size == 0:
            return 0.0
        return robust_std(r - np.median(r, axis=0))

    def strays(
        self, image: NDArray[np.uint8], where: NDArray[np.bool_] | None = None
    ) -> NDArray[np.bool_]:
        """The pixels of a picture already brought back to the sightings' camera that differ
        from the background like foreground where the robot never goes (those of ``where``,
        default all), in regions of at least 4 pixels: a person's arm, a box put down."""
        floor = self.floor if where is None else self.floor & where
        return _stray(image, self.background, floor, self.threshold)

    def stray_limit(self, where: NDArray[np.bool_] | None = None) -> float:
        """Stray pixels a picture may have before its scene is called changed: noise speckle
        has fewer, a person's arm more."""
        floor = self.floor if where is None else self.floor & where
        return max(_STRAY_MIN, _STRAY_SHARE * float(floor.sum()))

    def smooth_noise(self, images: ArrayLike, scale: float = 2.0, max_images: int = 16) -> float:
        """The white-noise deviation that would leave as much noise as the pictures carry
        once blurred by ``scale`` pixels, in grey levels, measured on their still pixels.

        JPEG quantises a sensor's noise away above its 8 x 8 blocks' first few frequencies
        and keeps the rest: a pixel-to-pixel estimate (:func:`vcs.sense.estimate_noise_std`)
        reads noise of deviation 5 at quality 70 as 0.5, the pictures' own spread about the
        background as 2.1, where their features, blurred by several pixels, hold as much
        noise as 5 would. This reads it where the features do (5.2 there)."""
        imgs = check_images(images, "images", shape=self.background.shape)
        still = self.still.astype(np.float32)
        weight = cv2.GaussianBlur(still, (0, 0), scale)
        inside = weight > 0.98  # far enough from the moving pixels that none leak in
        if inside.sum() < 16:
            return 0.0
        bg = self.background.astype(np.float32)
        step = max(1, len(imgs) // max(1, int(max_images)))
        values = []
        for img in imgs[::step][:max_images]:
            r = (img.astype(np.float32) - bg) * still[..., None]
            blurred = cv2.GaussianBlur(r, (0, 0), scale)[inside] / weight[inside][:, None]
            values.append(blurred - np.median(blurred, axis=0))
        # A Gaussian keeps sum(k^2) of white noise's deviation per axis, for OpenCV's
        # kernel k of that sigma (1 / (2 sqrt(pi) s) in the continuum; 10% less at 2 px).
        size = int(round(scale * 8 + 1)) | 1
        kernel = cv2.getGaussianKernel(size, scale, cv2.CV_64F).ravel()
        return robust_std(np.concatenate(values)) / float(kernel @ kernel)

    # -- bringing a picture back ------------------------------------------------------------

    def correct(self, image: ArrayLike, *, ignore: ArrayLike | None = None) -> Correction:
        """Bring one picture ``(H, W, 3)`` uint8 back to the sightings' camera.

        Parameters
        ----------
        image : array_like of shape (H, W, 3), uint8
        ignore : array_like of shape (H, W), bool, optional
            Pixels expected to differ from the background (known obstacles): left out of
            the fit and of the stray count.
        """
        if np.ndim(image) != 3:
            raise InputError(f"correct takes one (H, W, 3) picture, got {np.shape(image)}")
        img = check_images(image, "image", shape=self.background.shape, single=True)[0]
        keep = self.still.copy()
        if ignore is not None:
            keep &= ~np.asarray(ignore, dtype=bool)
        pic = img.astype(np.float32)
        quality = jpeg_quality(img) if self.bleeds_colour(img) else None
        gain, offset = self._light(pic, self.background, keep, quality)
        warp = np.eye(2, 3, dtype=np.float32)
        problem = None
        if self.registrable:
            warp, problem = self._register(pic, gain, offset, keep)
        h, w = img.shape[:2]
        back = pic
        unseen = np.zeros((h, w), bool)
        if not np.allclose(warp, np.eye(2, 3), atol=1e-3):
            flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
            back = np.asarray(
                cv2.warpAffine(pic, warp, (w, h), flags=flags, borderMode=cv2.BORDER_REPLICATE),
                np.float32,
            )
            # The strip the camera no longer sees is made up (the border repeated): the light
            # and the noise are read off the rest.
            seen = cv2.warpAffine(np.ones((h, w), np.uint8), warp, (w, h), flags=flags)
            keep &= cv2.erode(seen, np.ones((3, 3), np.uint8)).astype(bool)
            gain, offset = self._light(back, self.background, keep, quality)
            unseen = seen == 0
        corrected = np.clip(np.rint((back - offset) / gain), 0, 255).astype(np.uint8)
        self._unclip(corrected, back, gain, offset)
        # Where the robot never goes, the strip the camera no longer sees is the floor as the
        # sightings saw it (a 5 px nudge's repeated border read as 8% of the picture new);
        # where it goes, what is there now is unknown and stays as made up.
        fill = unseen & self.floor
        corrected[fill] = self.background[fill]
        # Counter-clockwise on the screen, as cv2.getRotationMatrix2D turns (y points down).
        rotation = math.degrees(math.atan2(float(warp[0, 1]), float(warp[0, 0])))
        # warp maps the background's pixels to the picture's: its content moved by
        # warp(x) - x, which at the image centre is the shift.
        centre = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
        shift = warp[:, :2].astype(np.float64) @ centre + warp[:, 2] - centre
        stray_mask = self.strays(corrected, keep)
        stray = int(stray_mask.sum())
        corr = Correction(
            image=corrected,
            gain=gain.astype(np.float64),
            offset=offset.astype(np.float64),
            shift=shift,
            rotation=rotation,
            noise_std=self._noise_of(corrected, keep),
            stray=stray,
            jpeg_quality=quality,
            problem=problem,
        )
        if corr.problem is None and corr.moved > self.max_shift:
            corr = _with_problem(corr, self._moved_words(corr))
        if corr.problem is None and stray > self.stray_limit(keep):
            corr = _with_problem(corr, self._stray_words(corrected, stray_mask))
        return corr

    def _light(
        self,
        pic: NDArray[np.float32],
        background: NDArray[np.uint8],
        keep: NDArray[np.bool_],
        quality: int | None,
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """:func:`_fit_light` of a picture, JPEG-compressed at ``quality`` after the light
        fell: a JPEG moves the floor's colour too (a flat block's colour is quantised), so
        the light is refit against the background lit as first found and compressed alike (a
        1% gain on blue read at quality 75 was 30 times the query's residual unit)."""
        gain, offset = _fit_light(pic, background, keep)
        if quality is None:
            return gain, offset
        lit = compress(relit(background, gain, offset), quality)
        more_gain, more_offset = _fit_light(pic, lit, keep)
        return more_gain * gain, more_gain * offset + more_offset

    def _noise_of(self, corrected: NDArray[np.uint8], keep: NDArray[np.bool_]) -> float:
        """A corrected picture's noise: its still pixels' spread, unless blurred they show
        half as much again, the mark of compressed noise (JPEG hides a sensor's noise from
        the pixel-to-pixel spread, 5 at quality 70 reading 2.1, and keeps it where the
        features look). One picture's blurred floor is only a few independent samples
        (white noise 5 reads 5.6 to 6.6 at 64 x 64), so it is taken only then."""
        return features_noise(
            self.measure_noise(corrected, keep), self.smooth_noise(corrected[None])
        )

    def _unclip(
        self,
        corrected: NDArray[np.uint8],
        picture: NDArray[np.float32],
        gain: NDArray[np.float32],
        offset: NDArray[np.float32],
    ) -> None:
        """Read the channels the picture clipped at 255 as the sightings' colour they can
        be, in place: brighter light saturates a bright part (the built-in arm's red, 220,
        under 20% more light), whose corrected value is then only a lower bound, 255 / gain,
        and reads as another colour (known 0.71 of the queries, against 1.00 unclipped).
        The colour is the most common of the sightings' that agrees with the unclipped
        channels within a few grey levels and reaches the bound in the clipped ones."""
        clipped = picture >= 254.5
        hit = clipped.any(axis=2)
        if not hit.any() or len(self.palette) == 0:
            return
        bound = (255.0 - offset) / gain - 1.5
        pal = self.palette.astype(np.float32)
        tolerance = 3.0 + 2.0 * max(self.noise_std, 1.0)
        colours, inverse = np.unique(
            np.concatenate([corrected[hit], clipped[hit].astype(np.uint8)], axis=1),
            axis=0,
            return_inverse=True,
        )
        fixed = colours[:, :3].copy()
        for i, row in enumerate(colours[:_UNCLIP_COLOURS]):
            mask = row[3:].astype(bool)
            ok = np.all(np.abs(pal[:, ~mask] - row[:3][~mask]) <= tolerance, axis=1)
            ok &= np.all(pal[:, mask] >= bound[mask], axis=1)
            if ok.any():
                # The palette is most common first: the first that fits.
                fixed[i, mask] = self.palette[int(np.argmax(ok)), mask]
        corrected[hit] = fixed[inverse.ravel()]

    def _register(
        self,
        pic: NDArray[np.float32],
        gain: NDArray[np.float32],
        offset: NDArray[np.float32],
        keep: NDArray[np.bool_],
    ) -> tuple[NDArray[np.float32], str | None]:
        """The warp taking the background's pixels to the picture's (a rotation about the
        image centre and a translation), or a problem when the picture cannot be lined up.

        Gauss-Newton on the squared difference of the grey pictures over the ``keep``
        pixels, coarse to fine (blurred by 4, 2, 1 and 0.5 pixels at 64 x 64, in
        proportion above): the blur widens the reach to several pixels, the last pass makes
        it exact. OpenCV's ECC takes a mask only of the moving picture, in its own frame,
        and pulls towards no motion where the moving parts are filled in; this fits the
        still pixels alone, in the background's frame.
        """
        grey = cv2.cvtColor(np.clip((pic - offset) / gain, 0, 255), cv2.COLOR_RGB2GRAY)
        h, w = grey.shape
        ys, xs = np.nonzero(keep)
        cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
        dxs, dys = (xs - cx).astype(np.float32), (ys - cy).astype(np.float32)
        theta, t = 0.0, np.zeros(2)
        unit = max(h, w) / 64.0
        ones = np.ones((h, w), np.float32)
        inverse = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        for sigma in (4.0 * unit, 2.0 * unit, 1.0 * unit, 0.5 * unit):
            ref = cv2.GaussianBlur(self._grey, (0, 0), sigma)
            moving = cv2.GaussianBlur(grey.astype(np.float32), (0, 0), sigma)
            target = ref[ys, xs]
            for _ in range(30):
                c, s_ = math.cos(theta), math.sin(theta)
                warp = _warp(theta, t, cx, cy)
                seen = cv2.warpAffine(
                    moving,
                    warp,
                    (w, h),
                    flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                    borderMode=cv2.BORDER_REPLICATE,
                )
                # Pixels brought from past the picture's border are made up (the border
                # repeated): left out.
                inside = cv2.warpAffine(ones, warp, (w, h), flags=inverse)[ys, xs] > 0.99
                gx = cv2.Sobel(seen, cv2.CV_32F, 1, 0, ksize=3)[ys, xs] / 8.0
                gy = cv2.Sobel(seen, cv2.CV_32F, 0, 1, ksize=3)[ys, xs] / 8.0
                # The light as it is at this warp (a gain and an offset of the grey picture):
                # fit on the unaligned picture, regression dilution on a textured floor halves
                # the gain, and a contrast left unmatched pulls the warp off (5 px read as
                # 5.24 px and a 0.5 degree turn).
                sample = np.asarray(seen[ys, xs], np.float32)
                grey_gain, grey_offset = _grey_light(sample, target, inside)
                r = sample - (grey_gain * target + grey_offset)
                # The picture's gradient, turned into the background's frame, by each motion.
                ix, iy = c * gx + s_ * gy, -s_ * gx + c * gy
                jac = np.stack([ix, iy, -dys * ix + dxs * iy], axis=1).astype(np.float64)
                # The robot moves with a moved camera, onto pixels that were still: what
                # differs by more than three robust deviations is damped (Huber), and what
                # differs by more than eight (a cup put down on the floor) left out.
                spread = max(1.4826 * float(np.median(np.abs(r))), 1.0)
                weight = np.minimum(1.0, 3.0 * spread / np.maximum(np.abs(r), 1e-6)) * inside
                weight[np.abs(r) > 8.0 * spread] = 0.0
                if not self.turn_registrable:
                    jac = jac[:, :2]
                normal = (jac * weight[:, None]).T @ jac
                if np.linalg.cond(normal) > 1e10:
                    break
                step = np.linalg.solve(normal, -(jac * weight[:, None]).T @ r)
                step = np.append(step, 0.0) if step.size == 2 else step
                t += step[:2] @ np.array([[c, s_], [-s_, c]])
                theta += float(step[2])
                if abs(step[0]) + abs(step[1]) < 1e-3 and abs(step[2]) < 1e-5:
                    break
        warp = _warp(theta, t, cx, cy)
        seen = cv2.warpAffine(
            grey.astype(np.float32),
            warp,
            (w, h),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_REPLICATE,
        )
        a, b = seen[ys, xs].astype(np.float64), self._grey[ys, xs].astype(np.float64)
        # Judged on the pixels that agree (a shadow or a new object is the stray count's to
        # name): do most agree, and does their texture line up?
        r = a - b
        agree = np.abs(r - np.median(r)) <= 3.0 * max(robust_std(r - np.median(r)), _MIN_NOISE)
        a, b = a[agree], b[agree]
        score = (
            float(np.corrcoef(a, b)[0, 1]) if a.size > 16 and a.std() > 0 and b.std() > 0 else 1.0
        )
        if agree.mean() < 0.3 or not np.isfinite(score) or score < 0.5:
            return warp, (
                "the camera moved or the scene changed: the picture lines up with the "
                f"sightings' background only to a correlation of {score:.2f}; {REMEDY}"
            )
        return warp, None

    def _moved_words(self, corr: Correction) -> str:
        dx, dy = corr.shift
        return (
            f"the camera moved: this picture is shifted {dx:+.1f} px right, {dy:+.1f} px down "
            f"and turned {corr.rotation:+.2f} degrees from the sightings' camera, more than vcs "
            f"corrects ({self.max_shift:.1f} px at the corners); {REMEDY}"
        )

    def _stray_words(self, corrected: NDArray[np.uint8], stray: NDArray[np.bool_]) -> str:
        n, labels, stats, centroids = cv2.connectedComponentsWithStats(
            stray.astype(np.uint8), connectivity=8
        )
        big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        region = labels == big
        x, y = centroids[big]
        area = int(stats[big, cv2.CC_STAT_AREA])
        ratio = (corrected[region].astype(np.float64) + 1) / (
            self.background[region].astype(np.float64) + 1
        )
        level = float(np.median(ratio))
        uniform = float(np.median(np.abs(ratio - level))) < 0.06 * level
        where = f"{area} px about (x {x:.0f}, y {y:.0f})"
        total = int(stray.sum())
        if uniform:
            return (
                f"the light changed in part of the scene: {where} are {level:.2f} times as "
                f"bright as in the sightings' background once the rest is matched ({total} px "
                f"in all where the robot never goes); {REMEDY}"
            )
        return (
            f"something new is in view: {where} where the robot never goes differ from the "
            f"sightings' background ({total} px in all). Take it out of view, picture it as an "
            f"obstacle, or {REMEDY}"
        )


def _palette(images: NDArray[np.uint8], pixels: int = 200_000) -> NDArray[np.uint8]:
    """The colours of a sample of the pictures' pixels, most common first (those seen once
    left out: noise)."""
    flat = images.reshape(-1, 3)
    step = max(1, len(flat) // pixels)
    colours, counts = np.unique(flat[::step], axis=0, return_counts=True)
    order = np.argsort(-counts, kind="stable")
    keep = order[counts[order] > 1]
    return np.ascontiguousarray(colours[keep if keep.size else order])


def _warp(theta: float, t: NDArray[np.float64], cx: float, cy: float) -> NDArray[np.float32]:
    """The affine warp ``x -> R(theta) (x - c) + c + t`` as OpenCV's 2 x 3 matrix."""
    c, s = math.cos(theta), math.sin(theta)
    rot = np.array([[c, -s], [s, c]])
    centre = np.array([cx, cy])
    return np.column_stack([rot, centre - rot @ centre + t]).astype(np.float32)


def features_noise(pixelwise: float, smooth: float) -> float:
    """The noise a picture's features hold, from a pixel-to-pixel estimate and
    :meth:`CameraModel.smooth_noise`: the pixel-to-pixel one, unless the blurred one reads
    half as much again, the mark of compressed noise (JPEG keeps a sensor's low frequencies
    and quantises away the high ones a pixel-to-pixel estimate reads)."""
    return smooth if smooth > 1.5 * pixelwise else pixelwise


def _grey_light(
    seen: NDArray[np.float32], target: NDArray[np.float32], inside: NDArray[np.bool_]
) -> tuple[float, float]:
    """``seen ~ a * target + b`` by least squares on the pixels within three robust
    deviations (the robot moved onto some), once refit."""
    x, y = target[inside].astype(np.float64), seen[inside].astype(np.float64)
    if x.size < 16 or float(np.std(x)) < 1e-6:
        return 1.0, 0.0
    a, b = 1.0, float(np.median(y - x))
    for _ in range(2):
        r = y - (a * x + b)
        spread = max(1.4826 * float(np.median(np.abs(r - np.median(r)))), 1.0)
        fit = np.abs(r - np.median(r)) <= 3.0 * spread
        if fit.sum() < 16 or float(np.std(x[fit])) < 1e-6:
            break
        a, b = (float(v) for v in np.polyfit(x[fit], y[fit], 1))
    return a, b


def _with_problem(corr: Correction, problem: str) -> Correction:
    return Correction(**{**corr.__dict__, "problem": problem})


def relit(
    images: NDArray[np.uint8], gain: NDArray[np.floating], offset: NDArray[np.floating]
) -> NDArray[np.uint8]:
    """``images`` under the light :meth:`CameraModel.correct` found, ``gain * images +
    offset`` per channel, as a camera writes it (rounded, clipped to 0..255)."""
    lit = images.astype(np.float32) * np.asarray(gain, np.float32) + np.asarray(offset, np.float32)
    return np.clip(np.rint(lit), 0, 255).astype(np.uint8)


def unlit(
    images: NDArray[np.uint8], gain: NDArray[np.floating], offset: NDArray[np.floating]
) -> NDArray[np.uint8]:
    """:func:`relit` undone: the light :meth:`CameraModel.correct` takes out of a picture."""
    back = (images.astype(np.float32) - np.asarray(offset, np.float32)) / np.asarray(
        gain, np.float32
    )
    return np.clip(np.rint(back), 0, 255).astype(np.uint8)


def _fit_light(
    pic: NDArray[np.float32], background: NDArray[np.uint8], keep: NDArray[np.bool_]
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Gain and offset per channel with ``pic ~ gain * background + offset`` on the ``keep``
    pixels, robustly: the median ratio to start, then least squares on the pixels within
    three robust standard deviations, three times. A channel whose kept background is nearly
    one colour fixes no offset: gain alone there."""
    gain = np.ones(3, np.float32)
    offset = np.zeros(3, np.float32)
    if keep.sum() < 16:
        return gain, offset
    p = pic[keep].astype(np.float64)
    b = background[keep].astype(np.float64)
    for c in range(3):
        x, y = b[:, c], p[:, c]
        lit = x > 16
        if lit.sum() < 16:
            continue
        g, o = float(np.median(y[lit] / x[lit])), 0.0
        with_offset = float(np.std(x)) >= 10.0
        for _ in range(3):
            r = y - (g * x + o)
            spread = max(1.4826 * float(np.median(np.abs(r - np.median(r)))), 2.0)
            fit = np.abs(r) <= 3.0 * spread
            if fit.sum() < 16:
                break
            if with_offset:
                g, o = (float(v) for v in np.polyfit(x[fit], y[fit], 1))
            else:
                g = float(x[fit] @ y[fit] / max(float(x[fit] @ x[fit]), 1e-9))
        if g > 0.05:
            gain[c], offset[c] = g, o
    return gain, offset


def _stray(
    corrected: NDArray[np.uint8],
    background: NDArray[np.uint8],
    floor: NDArray[np.bool_],
    threshold: float,
) -> NDArray[np.bool_]:
    """Pixels of ``floor`` that differ from the background like foreground, in regions of
    at least 4 pixels (noise speckle is not a change of the scene)."""
    diff = np.abs(corrected.astype(np.int16) - background.astype(np.int16)).max(axis=2)
    out = (diff > threshold) & floor
    if not out.any():
        return out
    n, labels, stats, _ = cv2.connectedComponentsWithStats(out.astype(np.uint8), connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= 4
    keep[0] = False
    return np.asarray(keep[labels], dtype=bool)
