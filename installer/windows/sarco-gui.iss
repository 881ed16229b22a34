; Inno Setup 6 (6.3 or later) script: dist\sarco_gui (installer\sarco-gui.spec, built on
; Windows) as one setup program, dist\sarco_gui-<version>-setup.exe. UNTESTED: see
; installer\WINDOWS.md.
;
;   "C:\Program Files (x86)\Inno Setup 6\ISCC.exe" installer\windows\sarco-gui.iss
;
; Nothing of the user's is installed here or removed by the uninstaller: settings, sessions,
; the calibration file and the log live in %LOCALAPPDATA%\sarco_gui (platformdirs). The
; uninstaller does not take the folder off the PATH again (to do).

; keep AppVersion equal to sarco_gui.__version__
#define AppName "sarco_gui"
#define AppVersion "0.1.0"
#define Bundle "..\..\dist\sarco_gui"

[Setup]
AppId={{3F6C2B8E-6D41-4C7A-9B52-2E8F0A7D5C19}
AppName={#AppName}
AppVersion={#AppVersion}
AppPublisher=sarco_gui developers
AppComments=Robotic ultrasound scanner for sarcopenia screening
DefaultDirName={autopf}\{#AppName}
DefaultGroupName={#AppName}
DisableProgramGroupPage=yes
ArchitecturesAllowed=x64compatible
ArchitecturesInstallIn64BitMode=x64compatible
PrivilegesRequired=admin
ChangesEnvironment=yes
OutputDir=..\..\dist
OutputBaseFilename={#AppName}-{#AppVersion}-setup
SetupIconFile=sarco_gui.ico
UninstallDisplayIcon={app}\sarco-gui.exe
Compression=lzma2/max
SolidCompression=yes
WizardStyle=modern

[Tasks]
Name: "desktopicon"; Description: "Create a desktop icon"; Flags: unchecked
Name: "addtopath"; Description: "Add the folder to the system PATH (for the sarco command line)"; Flags: unchecked

[Files]
; the whole bundle: the three executables and _internal\
Source: "{#Bundle}\*"; DestDir: "{app}"; Flags: ignoreversion recursesubdirs createallsubdirs

[Icons]
Name: "{group}\{#AppName}"; Filename: "{app}\sarco-gui.exe"
Name: "{group}\{#AppName} self-test"; Filename: "{cmd}"; \
  Parameters: "/k ""{app}\sarco-gui-console.exe"" --self-test"; WorkingDir: "{app}"
Name: "{group}\Uninstall {#AppName}"; Filename: "{uninstallexe}"
Name: "{autodesktop}\{#AppName}"; Filename: "{app}\sarco-gui.exe"; Tasks: desktopicon

[Registry]
Root: HKLM; Subkey: "SYSTEM\CurrentControlSet\Control\Session Manager\Environment"; \
  ValueType: expandsz; ValueName: "Path"; ValueData: "{olddata};{app}"; \
  Tasks: addtopath; Check: NotOnPath(ExpandConstant('{app}'))

[Run]
; the self-test in a console that stays open, so its one line can be read
Filename: "{cmd}"; Parameters: "/k ""{app}\sarco-gui-console.exe"" --self-test"; \
  WorkingDir: "{app}"; Description: "Run the self-test now (about half a minute)"; \
  Flags: postinstall unchecked
Filename: "{app}\sarco-gui.exe"; Description: "Start {#AppName}"; \
  Flags: postinstall nowait skipifsilent unchecked

[Code]
function NotOnPath(Dir: string): Boolean;
var
  Path: string;
begin
  if not RegQueryStringValue(HKEY_LOCAL_MACHINE,
      'SYSTEM\CurrentControlSet\Control\Session Manager\Environment', 'Path', Path) then
  begin
    Result := True;
    exit;
  end;
  Result := Pos(';' + Uppercase(Dir) + ';', ';' + Uppercase(Path) + ';') = 0;
end;
