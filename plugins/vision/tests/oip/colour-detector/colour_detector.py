"""A stand-in for a GPU detector behind an Open Inference Protocol server: an MLServer custom
runtime that finds objects by the colour word in their prompt (red, green, blue) and answers
boxes, scores and labels as trex's OIP detector contract says (plugins/vision/src/oip.rs)."""

import numpy as np
from mlserver import MLModel
from mlserver.codecs import NumpyCodec, StringCodec
from mlserver.types import InferenceRequest, InferenceResponse

MIN_PIXELS = 30


def colour_mask(image: np.ndarray, colour: str) -> np.ndarray:
    r, g, b = (image[..., i].astype(np.int32) for i in range(3))
    if colour == "red":
        return (r > 120) & (r > 2 * g) & (r > 2 * b)
    if colour == "green":
        return (g > 90) & (g > r + 40) & (g > b + 40)
    if colour == "blue":
        return (b > 120) & (b > r + 50) & (b > g + 50)
    return np.zeros(image.shape[:2], dtype=bool)


class ColourDetector(MLModel):
    async def load(self) -> bool:
        return True

    async def predict(self, payload: InferenceRequest) -> InferenceResponse:
        inputs = {i.name: i for i in payload.inputs}
        image = NumpyCodec.decode_input(inputs["image"]).astype(np.uint8)
        if image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"image must be H x W x 3, got shape {list(image.shape)}")
        prompts = StringCodec.decode_input(inputs["prompts"])
        boxes, scores, labels = [], [], []
        for prompt in prompts:
            colour = next((w for w in prompt.split() if w in ("red", "green", "blue")), None)
            if colour is None:
                continue
            mask = colour_mask(image, colour)
            count = int(mask.sum())
            if count < MIN_PIXELS:
                continue
            ys, xs = np.nonzero(mask)
            boxes.append([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
            area = (xs.max() + 1 - xs.min()) * (ys.max() + 1 - ys.min())
            scores.append(min(1.0, count / area))
            labels.append(prompt)
        outputs = [
            NumpyCodec.encode_output("boxes", np.array(boxes, dtype=np.float32).reshape(-1, 4)),
            NumpyCodec.encode_output("scores", np.array(scores, dtype=np.float32)),
            StringCodec.encode_output("labels", labels),
        ]
        return InferenceResponse(model_name=self.name, model_version=self.version, outputs=outputs)
