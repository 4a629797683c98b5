import { App } from "./app";
import "./style.css";

declare global {
  interface Window {
    /** The running studio (used by the e2e tests and benchmarks). */
    octexStudio: App;
  }
}

window.octexStudio = new App();
