"""The encoder model of the simulator is runtime.fake_hardware.EncoderModel (one
implementation, shared with the runtime's fake hardware; see that module for the conventions)."""
from runtime.fake_hardware import EncoderModel, EncoderSnapshot  # noqa: F401
