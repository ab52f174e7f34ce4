"""The live window a person drives in (pygame, the ``human`` extra): ``scene`` draws the bird's-eye
view from cached road tiles, ``window`` is the clock, heads-up line and input events, ``humans``
turns keyboard, wheel or gamepad into a human source that writes every step down."""
