/**
 * @module tools/tool
 * The contract of a map tool (zoom, query, ruler): a toolbar button and a map click handler.
 * The toolbar (tools/toolbar.js) keeps at most one click tool active.
 *
 * @typedef {Object} ClickTool
 * @property {string} id                      Button id suffix ("query", "ruler").
 * @property {string} title                   Tooltip.
 * @property {string} icon                    Button text (an icon glyph).
 * @property {(coordinate: number[]) => void} click  A map click while active (site metres).
 * @property {() => void} activate
 * @property {() => void} deactivate
 */
export {};
