//! Why the page's input was refused, as one type: the field at fault and what is wrong. It
//! crosses into JavaScript as an `Error` whose `message` names the field and whose `field`
//! property is the field's path (`controller.poles[2]`, `axes[0].factor`; `.` for the whole
//! input), so the page can show the message beside the field.

use sea_core::CoreError;
use sea_experiment::LoadError;
use wasm_bindgen::JsValue;

/// A refused input: the field's path and the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", self.text())]
pub struct InputError {
    /// Path of the field at fault; `.` for the input as a whole.
    pub field: String,
    /// What is wrong with it.
    pub message: String,
}

impl InputError {
    /// An error about the field at `field`.
    pub fn at(field: impl Into<String>, message: impl ToString) -> InputError {
        InputError {
            field: field.into(),
            message: message.to_string(),
        }
    }

    /// An error about the input as a whole.
    pub fn whole(message: impl ToString) -> InputError {
        InputError::at(".", message)
    }

    fn text(&self) -> String {
        match self.field.as_str() {
            "." => self.message.clone(),
            f => format!("{f}: {}", self.message),
        }
    }
}

impl From<LoadError> for InputError {
    fn from(e: LoadError) -> InputError {
        let field = e.path().to_string();
        let message = match e {
            LoadError::Format { message, .. } | LoadError::Invalid { message, .. } => message,
        };
        InputError::at(field, message)
    }
}

impl From<CoreError> for InputError {
    /// The core's errors name their value in the message (`axis value: must be positive`).
    fn from(e: CoreError) -> InputError {
        InputError::whole(e)
    }
}

impl From<InputError> for JsValue {
    fn from(e: InputError) -> JsValue {
        let js = js_sys::Error::new(&e.to_string());
        // Setting a property on a fresh Error object cannot fail.
        let _ = js_sys::Reflect::set(&js, &"field".into(), &e.field.as_str().into());
        js.into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_message_names_the_field_once() {
        let bad = sea_experiment::to_json(&sea_experiment::builtin("fig4").unwrap())
            .replace("\"poles\": [\n      -100.0", "\"poles\": [\n      50.0");
        let e = InputError::from(sea_experiment::from_json(&bad).unwrap_err());
        assert_eq!(e.field, "controller.poles[0]");
        assert_eq!(
            e.to_string(),
            "controller.poles[0]: must be negative, got 50"
        );
        assert_eq!(InputError::whole("empty").to_string(), "empty");
    }
}
