// Sign-in: trade the admin token for the session cookie, then go where the visitor was going.
import { api, ApiError } from "/js/lib/api.js";
import { showErrors } from "/js/lib/forms.js";

const form = document.getElementById("signin");
const input = document.getElementById("token");

function next() {
  const target = new URLSearchParams(location.search).get("next") || "/overview";
  // Only a path of this site: never an address elsewhere.
  return target.startsWith("/") && !target.startsWith("//") ? target : "/overview";
}

form.addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const button = form.querySelector("button");
  button.disabled = true;
  try {
    await api.post("/api/session", { token: input.value }, { quiet401: true });
    input.value = "";
    location.replace(next());
  } catch (e) {
    if (e instanceof ApiError) showErrors(form, e);
    else throw e;
  } finally {
    button.disabled = false;
  }
});
input.focus();
