//! `fmuResourceLocation`: a `file:` URI (`file:///path`, `file:/path`, `file://localhost/path`,
//! percent-encoded) turned into a directory path.

use std::path::PathBuf;

use url::Url;

/// Why a resource location names no local directory.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UriError {
    #[error("resource location {location:?} is not a URI: {source}")]
    NotUri {
        location: String,
        source: url::ParseError,
    },
    #[error("resource location {0:?} is not a file: URI")]
    NotFile(String),
    #[error("resource location {0:?} names no local path")]
    NotLocal(String),
}

/// The local directory a resource location URI names.
pub fn resource_directory(location: &str) -> Result<PathBuf, UriError> {
    let url = Url::parse(location).map_err(|source| UriError::NotUri {
        location: location.into(),
        source,
    })?;
    if url.scheme() != "file" {
        return Err(UriError::NotFile(location.into()));
    }
    url.to_file_path()
        .map_err(|()| UriError::NotLocal(location.into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_the_forms_masters_send() {
        for (uri, path) in [
            ("file:///tmp/fmu/resources", "/tmp/fmu/resources"),
            ("file:/tmp/fmu/resources", "/tmp/fmu/resources"),
            ("file://localhost/tmp/fmu/resources", "/tmp/fmu/resources"),
            ("file:///tmp/my%20fmu/resources/", "/tmp/my fmu/resources/"),
            ("file:///tmp/my fmu/resources", "/tmp/my fmu/resources"),
        ] {
            assert_eq!(resource_directory(uri), Ok(PathBuf::from(path)), "{uri}");
        }
    }

    #[test]
    fn refuses_what_is_not_a_local_file() {
        assert!(matches!(
            resource_directory("http://example.org/r"),
            Err(UriError::NotFile(_))
        ));
        assert!(matches!(
            resource_directory("/tmp/plain/path"),
            Err(UriError::NotUri { .. })
        ));
        assert!(matches!(
            resource_directory("file://remotehost/tmp"),
            Err(UriError::NotLocal(_))
        ));
    }
}
