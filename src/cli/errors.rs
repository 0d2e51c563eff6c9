//! The one place where a command's error becomes what the user reads and the exit code: the
//! chain of causes said once each, in the user's paths, without the OS's error numbers or our
//! temporary files' names.

use std::process::ExitCode;

use moodshift::media::MediaError;
use moodshift::project::ProjectError;
use moodshift::track::TrackError;

/// Prints the outcome of a command and gives its exit code: 0, 130 when cancelled (Ctrl-C,
/// SIGTERM, SIGHUP), 1 on an error.
pub fn exit_code(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if cancelled(&e) => {
            eprintln!("stopped: cancelled; no output was written");
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {}", message(&e));
            ExitCode::FAILURE
        }
    }
}

/// Whether the command stopped because the user asked it to.
fn cancelled(e: &anyhow::Error) -> bool {
    matches!(e.downcast_ref::<MediaError>(), Some(MediaError::Cancelled))
        || matches!(
            e.downcast_ref::<TrackError>(),
            Some(TrackError::Media(MediaError::Cancelled))
        )
        || matches!(
            e.downcast_ref::<ProjectError>(),
            Some(ProjectError::Track(TrackError::Media(
                MediaError::Cancelled
            )))
        )
}

/// The error in one line: each cause that does not already appear in the ones before it (our
/// errors often carry their source's text), joined by ": ", then cleaned by [`plain`].
pub fn message(e: &anyhow::Error) -> String {
    let mut said: Vec<String> = Vec::new();
    for cause in e.chain() {
        let text = plain(&cause.to_string());
        if text.is_empty() || said.iter().any(|s| s.contains(&text)) {
            continue;
        }
        said.push(text);
    }
    said.join(": ")
}

/// `text` without the OS's error numbers (" (os error 28)") and with our temporary files'
/// names (".out.mp4.moodshift-partial-5556", ".moodshift-project-PxCYHQ.partial") replaced by
/// what the user named or by "a temporary file".
pub fn plain(text: &str) -> String {
    let mut out = text.to_string();
    while let Some(at) = out.find(" (os error ") {
        let Some(end) = out[at..].find(')') else {
            break;
        };
        out.replace_range(at..at + end + 1, "");
    }
    // ".NAME.moodshift-partial-PID" is the partial file of NAME.
    const PARTIAL: &str = ".moodshift-partial-";
    while let Some(at) = out.find(PARTIAL) {
        let digits = out[at + PARTIAL.len()..]
            .find(|c: char| !c.is_ascii_digit())
            .map_or(out.len(), |n| at + PARTIAL.len() + n);
        // The name starts after the "." that begins the file name.
        let start = out[..at].rfind(['/', '\'', ' ', '`']).map_or(0, |i| i + 1);
        let name = out[start..at]
            .strip_prefix('.')
            .unwrap_or(&out[start..at])
            .to_string();
        out.replace_range(start..digits, &name);
    }
    const PROJECT_TEMP: &str = ".moodshift-project-";
    while let Some(at) = out.find(PROJECT_TEMP) {
        let start = out[..at].rfind(['\'', ' ', '`']).map_or(0, |i| i + 1);
        let end = out[at..]
            .find(".partial")
            .map_or(out.len(), |n| at + n + ".partial".len());
        out.replace_range(start..end, "a temporary file beside the project");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn os_error_numbers_and_temporary_names_are_left_out() {
        assert_eq!(
            plain(
                "cannot write 'clips/.out.mp4.moodshift-partial-5556': No space left on device (os error 28)"
            ),
            "cannot write 'clips/out.mp4': No space left on device"
        );
        assert_eq!(
            plain("cannot write '.out.mp4.moodshift-partial-12': denied"),
            "cannot write 'out.mp4': denied"
        );
        assert_eq!(
            plain("writing /tmp/p/.moodshift-project-PxCYHQ.partial failed"),
            "writing a temporary file beside the project failed"
        );
    }

    #[test]
    fn a_cause_already_said_is_not_repeated() {
        let os = std::io::Error::from_raw_os_error(2);
        let e = anyhow::Error::new(os)
            .context("cannot read 'a.ron': No such file or directory (os error 2)")
            .context("loading the project");
        assert_eq!(
            message(&e),
            "loading the project: cannot read 'a.ron': No such file or directory"
        );
    }
}
