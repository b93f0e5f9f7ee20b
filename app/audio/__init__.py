"""Sound in and out for the Playback tab: devices, a clip player that reports what is heard, the microphone.

- :mod:`app.audio.backend`: the devices behind a small interface, :class:`~app.audio.backend.AudioBackend`:
  PortAudio through sounddevice in the app (:class:`~app.audio.portaudio.SoundDeviceBackend`), and a
  deterministic fake clock for the tests (:class:`~app.audio.fake.FakeBackend`, no threads).
- :mod:`app.audio.player`: :class:`~app.audio.player.Player` plays a mono clip and answers the clip time
  the output device is playing now, from the output stream's own clock (the picture follows it).
- :mod:`app.audio.capture`: :class:`~app.audio.capture.Capture`, a microphone stream whose callback only
  queues blocks, and :class:`~app.audio.capture.Recorder`, which writes them to a temporary WAV.

No Qt here: the logic is tested without a GUI, against the fake backend and through a PulseAudio null sink.
"""
