"""Progress on a terminal, silence elsewhere."""
import io

from hsv_ros.progress import Progress


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_on_a_terminal_shows_time_cases_and_speed() -> None:
    stream = Tty()
    p = Progress(5, 200.0, stream=stream, max_rate=1e9)
    p.start_case(2, 'minus40')
    p.case_start -= 1.0  # one second of wall time has passed
    p.update(50.0)
    p.finish()
    text = stream.getvalue()
    assert '[2/5 done] minus40' in text and 't =   50.0 / 200 s' in text and 'x real time' in text
    assert text.endswith(b'[5/5 done]\\x1b[K\\n'.decode('unicode_escape'))


def test_progress_is_silent_off_a_terminal_or_when_quiet() -> None:
    for stream, enabled in ((io.StringIO(), True), (Tty(), False)):
        p = Progress(1, 10.0, enabled=enabled, stream=stream)
        p.start_case(0, 'nominal')
        p.update(5.0, force=True)
        p.finish()
        assert stream.getvalue() == ''
